"""The ``tdavq_sim`` node: a PyBullet world behind the planner's topic contract.

Publishes ``pose`` (PoseStamped), ``range`` (LaserScan, mazes) and ``wrench`` (WrenchStamped, peg)
in SI units; consumes ``cmd_vel`` (TwistStamped, or Twist with ``stamped: false``), mapping the
velocity's direction to the nearest of the world's actions (a zero velocity holds still); stops
when commands go stale (``cmd_timeout``), as real drivers do; offers ``~/reset``.

Three clocks (``mode``):
- ``realtime``: a wall-clock timer at ``rate`` Hz takes one world step per tick with the latest
  fresh command.
- ``freerun``: the sim owns time and publishes ``/clock`` but never waits: a wall-clock timer
  at ``rate * rtf`` Hz advances the clock by ``1 / rate`` and takes one world step with the
  latest command that is fresher than ``cmd_timeout`` of sim time, as Gazebo runs (a planner
  with ``use_sim_time`` and no ``lockstep``). At a high ``rtf`` the timer may fall behind: the
  sim then runs slower than ``rtf``, never skipping a step.
- ``lockstep``: the sim owns time. It publishes ``/clock``; every command stamped with the
  current time takes one world step (zero: none) and advances the clock by ``1 / rate``, then the
  new observation and the new time are published. Until a planner answers, the clock holds:
  the current period is published again every ``idle_republish`` wall seconds, so a planner that
  joins late hears it and its first answer is for the period it saw, however long it took to
  start. A planner that answered and then stays silent for ``cmd_wait`` is late: one period
  passes without it (counted and logged) and the clock holds again. The planner runs with
  ``use_sim_time`` and its ``control_rate`` equal to ``rate``: one physics step per control
  tick, no observation missed, as fast as messages go (and ``lockstep: true``).

``dynamics: realistic`` drives the world as a real base (``dynamics.py``; ``base:
differential``: a unicycle that obeys ``linear.x`` and ``angular.z`` only, ``diff_base.py``).
The pose carries the base's heading as its orientation (REP 103); the scan is in the base's
frame (``angle_min`` turned by its true heading). ``~/truth`` and ``~/starts`` are ground truth
for tests and benchmarks.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from sim_bridge.diff_base import DiffRobot
from sim_bridge.dynamics import RealisticRobot
from sim_bridge.params import SIM_NODE, SimSettings, WorldParams, read_section
from sim_bridge.sim_messages import occupancy_msg, scan_msg
from sim_bridge.worlds import MazeWorld, make_world
from tdavq_ros.core.schema import specs
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.run_config import config_dir

#: ~/truth rows (tests, benchmarks): sim time, true position (m), a wall or contact, metres
#: moved, true heading (rad)
TRUTH_FIELDS = "t,x,y,contact,moved,yaw"
#: ~/starts rows: sim time, the true start of each trial (m, rad)
START_FIELDS = "t,x,y,yaw"
STEADY = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)
STOP = (0.0, 0.0, 0.0)


class Sim(Node):
    def __init__(self) -> None:
        super().__init__("tdavq_sim")
        self.s, wp = self._declare()
        self.lockstep = self.s.mode == "lockstep"
        self.freerun = self.s.mode == "freerun"
        self.own_clock = self.lockstep or self.freerun  # sim time, published on /clock
        if self.s.base == "differential" and self.s.dynamics != "realistic":
            raise ValueError("base: differential needs dynamics: realistic (the ideal sim moves "
                             "one step in the commanded direction)")  # fmt: skip
        self.world = make_world(wp)
        self.is_maze = isinstance(self.world, MazeWorld)
        self.dirs = (
            self.world.dirs
            if not self.is_maze
            else [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)]
        )
        self.dt = 1.0 / self.s.rate
        self.tick = 0  # lock-step steps taken; time = 1 s + tick / rate (no float drift)
        self.t = 1.0  # lock-step sim time (s); starts at 1 s, ROS treats 0 as "unset"
        self.cmd: tuple[float, float, float] = STOP
        self.cmd_wall = -1e9
        self.cmd_t = -1e9  # freerun: sim time of the last command
        self.turn_warned = False
        self.last_cmd_wall = time.monotonic()
        self.in_loop = False  # lock-step: a planner answered the last period
        self.late = 0  # lock-step periods advanced without the planner's command
        self.steps = 0
        qos = ros_io.LOCKSTEP_QOS if self.lockstep else ros_io.SENSOR_QOS
        log = self.get_logger()

        def pub(mtype: Any, topic: str, q: Any) -> Any:
            return self.create_publisher(
                mtype, topic, q, event_callbacks=ros_io.warn_only_pub(log, topic)
            )

        self.odometry = self.s.pose_type == "odometry"
        self.pose_pub = pub(Odometry if self.odometry else PoseStamped, "pose", qos)
        self.range_pub = pub(LaserScan, "range", qos) if self.is_maze else None
        self.wrench_pub = None if self.is_maze else pub(WrenchStamped, "wrench", qos)
        self.clock_pub = (
            self.create_publisher(
                Clock, "/clock", ros_io.LOCKSTEP_QOS, event_callbacks=ros_io.quiet_pub()
            )
            if self.own_clock
            else None
        )
        mtype = TwistStamped if self.s.stamped else Twist
        self.create_subscription(
            mtype,
            "cmd_vel",
            self._on_cmd,
            ros_io.LOCKSTEP_QOS if self.lockstep else ros_io.COMMAND_QOS,
            event_callbacks=ros_io.warn_only_sub(log, "cmd_vel"),
        )
        self.create_service(Trigger, "~/reset", self._on_reset)
        # the world's geometry, once and latched: RViz shows it, a bag keeps it for the analysis
        self.map_pub = self.create_publisher(
            OccupancyGrid, "map", ros_io.LATCHED_QOS, event_callbacks=ros_io.quiet_pub()
        )
        self.map_pub.publish(occupancy_msg(self.world, self.s.frame_id, self._now()))
        self.truth_pub = self.create_publisher(
            Float64MultiArray, "~/truth", ros_io.LOCKSTEP_QOS, event_callbacks=ros_io.quiet_pub()
        )
        self.truth = ros_io.Batcher(self.truth_pub, TRUTH_FIELDS)
        self.starts_pub = self.create_publisher(
            Float64MultiArray, "~/starts", ros_io.HISTORY_QOS, event_callbacks=ros_io.quiet_pub()
        )
        self.listeners = {"range": False, "truth": False}
        self._count_listeners()
        self.create_timer(1.0, self._count_listeners, clock=STEADY)
        self._clock_msg = Clock()
        self._pose_msg = Odometry() if self.odometry else PoseStamped()
        self._pose_msg.header.frame_id = self.s.frame_id
        if self.odometry:
            self._pose_msg.child_frame_id = "base_link"
        self._pose = self._pose_msg.pose.pose if self.odometry else self._pose_msg.pose
        self._pose.orientation.w = 1.0
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = self.s.frame_id
        self.obs, _ = self.world.reset(seed=self.s.seed)
        self.real: Any = None
        if self.s.dynamics == "realistic":
            make = DiffRobot if self.s.base == "differential" else RealisticRobot
            self.real = make(self.world, self.s, self.s.seed)
            if self.s.base == "differential":  # its odometry, its heading
                self.obs = self.real.observation(False)
        self.odom_next = self.t  # own clock, realistic: when the next odometry sample is due
        if self.real is not None and not self.own_clock and self.s.odom_rate:
            self.create_timer(1.0 / self.s.odom_rate, self._publish_odometry)
        if self.lockstep:
            self.create_timer(
                self.s.idle_republish / 2,
                self._idle,
                clock=STEADY,
            )
            self._publish_clock()
        elif self.freerun:
            self.create_timer(self.dt / self.s.rtf, self._freerun_tick, clock=STEADY)
            self._publish_clock()
        else:
            self.create_timer(self.dt, self._realtime_tick)
        self._publish_start()
        self._publish_obs()
        rtf = f" x{self.s.rtf:g}" if self.freerun else ""
        base = f", a realistic {self.s.base} base" if self.real is not None else ""
        self.get_logger().info(
            f"{wp.world} ({self.s.task_file or 'default'}), {self.s.mode}{rtf} at "
            f"{self.s.rate} Hz{base}"
        )

    def _declare(self) -> tuple[SimSettings, WorldParams]:
        """Declare the node's and the world's parameters from their one declaration, the
        task file's values as defaults (the file is read once)."""
        f, spec = specs(SimSettings)["task_file"]
        name = self.declare_parameter(
            "task_file", f.default, ros_io.descriptor("task_file", spec.doc, "", read_only=True)
        ).value
        path = Path(name) if name else config_dir() / "open_maze.yaml"
        values = read_section(path, SIM_NODE)
        WorldParams.from_file(path)  # a bad or unknown key in the file: ValueError naming it
        own = ros_io.declare_settings(self, SimSettings, "", values, skip=("task_file",))
        world = ros_io.declare_settings(self, WorldParams, "", values)
        get = self.get_parameter
        s = SimSettings.from_dict({"task_file": name, **{k: get(k).value for k in own}})
        w = {k: ros_io.setting_value(get(k).value) for k in world}
        w["max_steps"] = 2**31 - 1  # trials are the planner's business
        return s, WorldParams.from_dict(w).resolved(path)

    # -- time ----------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.t if self.own_clock else time.time()  # ROS time is the system clock here

    def _publish_clock(self) -> None:
        ros_io.set_stamp(self._clock_msg.clock, self.t)
        self.clock_pub.publish(self._clock_msg)

    # -- commands ------------------------------------------------------------------------------
    def _on_cmd(self, msg: Any) -> None:
        tw = msg.twist if self.s.stamped else msg
        self.cmd = (tw.linear.x, tw.linear.y, tw.angular.z)
        self.cmd_wall = time.monotonic()
        if self.cmd[2] and self.real is None and not self.turn_warned:
            self.turn_warned = True
            self.get_logger().warn(
                "commands carry angular.z, which the ideal sim ignores: a differential planner "
                "needs dynamics: realistic, base: differential"
            )
        if self.freerun:
            self.cmd_t = self.t
            if self.real is not None:
                self.real.command(self.cmd, self.t)
            return
        if not self.lockstep:
            if self.real is not None:
                self.real.command(self.cmd, self.cmd_wall)
            return
        if self.s.stamped and abs(ros_io.stamp_to_s(msg.header.stamp) - self.t) > 1e-6:
            return  # a command for another tick (late or duplicate): not this step's
        self.last_cmd_wall = self.cmd_wall
        self.in_loop = True
        if self.real is not None:
            self.real.command(self.cmd, self.t)
        self._advance()

    def _action(self) -> int:
        vx, vy = self.cmd[0], self.cmd[1]
        if math.hypot(vx, vy) < 1e-9:
            return -1
        return max(range(len(self.dirs)), key=lambda a: vx * self.dirs[a][0] + vy * self.dirs[a][1])

    def _advance(self) -> None:
        """Lock-step: one period with the current command, then its observation and time."""
        if self.real is not None:
            contact, moved = self.real.advance(self.t, self.dt)
        else:
            a = self._action()
            contact, moved = False, 0.0
            if a >= 0:
                before = self.obs["pose"]
                self.obs, _, _, _, info = self.world.step(a)
                contact = bool(info["bump"] or info.get("contact"))
                moved = float(math.dist(self.obs["pose"], before))
                self.steps += 1
        self.tick += 1
        self.t = 1.0 + self.tick * self.dt
        # a new odometry sample when due (every period passes on a planner's answer, or once
        # after it fell silent: no period passes before the first answer)
        if self.real is not None and self.t >= self.odom_next - 1e-9:
            self.obs = self.real.observation(self._range_wanted())
            self.odom_next = self.t + (1.0 / self.s.odom_rate if self.s.odom_rate else 0.0)
        self._publish_truth(contact, moved)
        self._publish_obs()
        self._publish_clock()

    def _idle(self) -> None:
        """Lock-step without a command. While nobody answers, the clock holds and the current
        period is published again every ``idle_republish`` (a planner that joins late hears it).
        Advancing instead (every 50 ms) made a run depend on start-up time: a first answer
        later than that was for a period already gone, and the robot started a period after
        the planner's move began. A planner that answered the last period and stays silent for
        ``cmd_wait`` is late: one period passes without it (counted and logged; a re-activated
        or restarted planner then has a period it has not answered) and the clock holds."""
        now = time.monotonic()
        if self.in_loop:
            if now - self.last_cmd_wall <= self.s.cmd_wait:
                return
            self.late += 1
            self.get_logger().warn(
                f"no command for t = {self.t:.3f} s within cmd_wait = {self.s.cmd_wait} s: "
                f"the clock advances without it ({self.late} so far)",
                throttle_duration_sec=5.0,
            )
            self.in_loop = False
            self.last_cmd_wall = now
            self.cmd = STOP
            self._advance()
        elif now - self.last_cmd_wall > self.s.idle_republish:
            self.last_cmd_wall = now
            self._publish_obs()
            self._publish_clock()

    def _freerun_tick(self) -> None:
        """Free-running: one period with the latest fresh command, whoever answers."""
        if self.t - self.cmd_t > self.s.cmd_timeout and self.cmd != STOP:
            self.cmd = STOP  # stale: stop, as real drivers do
            if self.real is not None:
                self.real.command(self.cmd, self.t)
        self._advance()

    def _realtime_tick(self) -> None:
        now = time.monotonic()
        if now - self.cmd_wall > self.s.cmd_timeout and self.cmd != STOP:
            self.cmd = STOP  # stale: stop, as real drivers do
            if self.real is not None:
                self.real.command(self.cmd, now)
        if self.real is not None:
            contact, moved = self.real.advance(now - self.dt, self.dt)
            self._publish_truth(contact, moved)
            if not self.s.odom_rate:
                self._publish_odometry()
            return
        a = self._action()
        if a >= 0:
            self.obs = self.world.step(a)[0]
            self.steps += 1
        self._publish_obs()

    def _publish_odometry(self) -> None:
        """Realistic, real time: the base's report (noisy, stamped on its own clock)."""
        self.obs = self.real.observation(self._range_wanted())
        self._publish_obs(self.get_clock().now().nanoseconds * 1e-9 + self.s.clock_offset)

    def _range_wanted(self) -> bool:
        return self.listeners["range"]

    def _count_listeners(self) -> None:
        """Who listens to the optional outputs (once a second: the graph query costs)."""
        self.listeners["range"] = bool(self.range_pub and self.range_pub.get_subscription_count())
        self.listeners["truth"] = self.truth_pub.get_subscription_count() > 0

    def _publish_truth(self, contact: bool, moved: float) -> None:
        """``~/truth`` (tests, benchmarks), a row each period: where the robot really is (m),
        whether a wall or contact stopped it, how far it moved (m); sent in batches."""
        if not self.listeners["truth"]:
            return
        x, y, yaw = self._truth()
        self.truth.add([self._now(), x, y, float(contact), moved, yaw])

    def _truth(self) -> tuple[float, float, float]:
        """Where the robot really is: x, y (m), heading (rad)."""
        if self.real is None:
            x, y = (float(v) for v in self.obs["pose"])
            return x, y, 0.0
        x, y = (float(v) for v in self.real.true_pose())
        return x, y, float(getattr(self.real, "true_yaw", lambda: 0.0)())

    def _publish_start(self) -> None:
        """``~/starts``: where a trial starts (the first one, and after each reset)."""
        self.starts_pub.publish(ros_io.row_msg(START_FIELDS, [self._now(), *self._truth()]))

    # -- outputs -------------------------------------------------------------------------------
    def _publish_obs(self, at: float | None = None) -> None:
        t = self._now() if at is None else at
        stamp = ros_io.s_to_stamp(t)
        frame = self.s.frame_id
        msg, pose = self._pose_msg, self._pose  # filled in and sent each step
        ros_io.set_stamp(msg.header.stamp, t)
        pose.position.x, pose.position.y = (float(v) for v in self.obs["pose"])
        yaw = float(self.obs.get("yaw", 0.0))
        pose.orientation.z, pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
        if self.odometry and self.real is not None and hasattr(self.real, "velocity"):
            msg.twist.twist.linear.x, msg.twist.twist.angular.z = self.real.velocity()
        if self.listeners["range"]:  # in the base's frame: turned by its true heading
            frame = "base_scan" if self.s.base == "differential" else self.s.frame_id
            r = self.world.params.beam_range * self.world.unit
            self.range_pub.publish(scan_msg(self.obs["ranges"], self._truth()[2], r, frame, stamp))
        if self.wrench_pub is not None:
            w = self._wrench_msg
            ros_io.set_stamp(w.header.stamp, t)
            fx, fy, mz = (float(v) for v in self.obs["wrench"])
            w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = fx, fy, mz
            self.wrench_pub.publish(w)
        self.pose_pub.publish(msg)  # last: the planner's tick waits for the pose

    def _on_reset(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        """Reset the world. In lock-step the new observation opens a new period, so every
        observation stamped after the last commanded period is one of the new trial."""
        self.obs, _ = self.world.reset()
        self.cmd = STOP
        if self.real is not None:
            self.real.reset()
            self.obs = self.real.observation(self._range_wanted())
        self._publish_start()
        if self.lockstep:
            self.last_cmd_wall = time.monotonic()
            self.tick += 1
            self.t = 1.0 + self.tick * self.dt
            self._publish_obs()
            self._publish_clock()
        else:
            self._publish_obs()
        resp.success = True
        x, y = (float(v) for v in self.obs["pose"])
        resp.message = f"new trial at ({x:.3f}, {y:.3f}) m, t = {self._now():.3f} s"
        return resp


def main(args: list[str] | None = None) -> int:
    return ros_io.run_node(Sim, "tdavq_sim", args, on_exit=lambda node: node.world.close())


if __name__ == "__main__":
    sys.exit(main())
