"""The ``tdavq_sim`` node: a PyBullet world behind the planner's topic contract.

Publishes ``pose`` (PoseStamped), ``range`` (LaserScan, mazes) and ``wrench`` (WrenchStamped, peg)
in SI units; consumes ``cmd_vel`` (TwistStamped, or Twist with ``stamped: false``), mapping the
velocity's direction to the nearest of the world's actions (a zero velocity holds still); stops
when commands go stale (``cmd_timeout``), as real drivers do; offers ``~/reset``.

Two clocks (``mode``):
- ``realtime``: a wall-clock timer at ``rate`` Hz takes one world step per tick with the latest
  fresh command.
- ``lockstep``: the sim owns time. It publishes ``/clock``; every command stamped with the
  current time takes one world step (zero: none) and advances the clock by ``1 / rate``, then the
  new observation and the new time are published. Until a planner answers, the clock holds:
  the current period is published again every ``idle_republish`` wall seconds, so a planner that
  joins late hears it and its first answer is for the period it saw, however long it took to
  start. A planner that answered and then stays silent for ``cmd_wait`` is late: one period
  passes without it (counted and logged) and the clock holds again. The planner runs with
  ``use_sim_time`` and its ``control_rate`` equal to ``rate``: one physics step per control
  tick, no observation missed, as fast as messages go.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from sim_bridge.dynamics import RealisticRobot
from sim_bridge.params import SIM_NODE, SimSettings, WorldParams, read_section
from sim_bridge.worlds import MazeWorld, make_world
from tdavq_ros.core.schema import specs
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.run_config import config_dir

#: ~/truth rows (tests, benchmarks): sim time, true position (m), a wall or contact, metres moved
TRUTH_FIELDS = "t,x,y,contact,moved"
STEADY = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)


class Sim(Node):
    def __init__(self) -> None:
        super().__init__("tdavq_sim")
        self.s, wp = self._declare()
        self.lockstep = self.s.mode == "lockstep"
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
        self.cmd: tuple[float, float] = (0.0, 0.0)
        self.cmd_wall = -1e9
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

        self.pose_pub = pub(PoseStamped, "pose", qos)
        self.range_pub = pub(LaserScan, "range", qos) if self.is_maze else None
        self.wrench_pub = None if self.is_maze else pub(WrenchStamped, "wrench", qos)
        self.clock_pub = (
            self.create_publisher(
                Clock, "/clock", ros_io.LOCKSTEP_QOS, event_callbacks=ros_io.quiet_pub()
            )
            if self.lockstep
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
        self.map_pub.publish(self._map())
        self.truth_pub = self.create_publisher(
            Float64MultiArray, "~/truth", ros_io.LOCKSTEP_QOS, event_callbacks=ros_io.quiet_pub()
        )
        self.truth = ros_io.Batcher(self.truth_pub, TRUTH_FIELDS)
        self.listeners = {"range": False, "truth": False}
        self._count_listeners()
        self.create_timer(1.0, self._count_listeners, clock=STEADY)
        self._clock_msg = Clock()
        self._pose_msg = PoseStamped()
        self._pose_msg.header.frame_id = self.s.frame_id
        self._pose_msg.pose.orientation.w = 1.0
        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = self.s.frame_id
        self.obs, _ = self.world.reset(seed=self.s.seed)
        realistic = self.s.dynamics == "realistic"
        self.real = RealisticRobot(self.world, self.s, self.s.seed) if realistic else None
        self.odom_next = self.t  # lock-step, realistic: when the next odometry sample is due
        if realistic and not self.lockstep and self.s.odom_rate:
            self.create_timer(1.0 / self.s.odom_rate, self._publish_odometry)
        if self.lockstep:
            self.create_timer(
                self.s.idle_republish / 2,
                self._idle,
                clock=STEADY,
            )
            self._publish_clock()
        else:
            self.create_timer(self.dt, self._realtime_tick)
        self._publish_obs()
        self.get_logger().info(
            f"{wp.world} ({self.s.task_file or 'default'}), {self.s.mode} at {self.s.rate} Hz"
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
        return s, WorldParams.from_dict(w)

    def _map(self) -> OccupancyGrid:
        """The walls (mazes) or the surface and hole (peg) as nav_msgs/OccupancyGrid, SI."""
        occ, x0, y0, res = self.world.occupancy()
        L = self.world.unit
        m = OccupancyGrid()
        m.header.frame_id = self.s.frame_id
        m.header.stamp = ros_io.s_to_stamp(self._now())
        m.info.resolution = float(res * L)
        m.info.height, m.info.width = occ.shape
        m.info.origin.position.x, m.info.origin.position.y = float(x0 * L), float(y0 * L)
        m.info.origin.orientation.w = 1.0
        m.data = (occ.astype("int8") * 100).ravel().tolist()
        return m

    # -- time ----------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.t if self.lockstep else time.time()  # ROS time is the system clock here

    def _publish_clock(self) -> None:
        ros_io.set_stamp(self._clock_msg.clock, self.t)
        self.clock_pub.publish(self._clock_msg)

    # -- commands ------------------------------------------------------------------------------
    def _on_cmd(self, msg: Any) -> None:
        tw = msg.twist if self.s.stamped else msg
        self.cmd = (tw.linear.x, tw.linear.y)
        self.cmd_wall = time.monotonic()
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
        vx, vy = self.cmd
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
            self.cmd = (0.0, 0.0)
            self._advance()
        elif now - self.last_cmd_wall > self.s.idle_republish:
            self.last_cmd_wall = now
            self._publish_obs()
            self._publish_clock()

    def _realtime_tick(self) -> None:
        now = time.monotonic()
        if now - self.cmd_wall > self.s.cmd_timeout and self.cmd != (0.0, 0.0):
            self.cmd = (0.0, 0.0)  # stale: stop, as real drivers do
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
        x, y = (float(v) for v in (self.real.true_pose() if self.real else self.obs["pose"]))
        self.truth.add([self._now(), x, y, float(contact), moved])

    # -- outputs -------------------------------------------------------------------------------
    def _publish_obs(self, at: float | None = None) -> None:
        t = self._now() if at is None else at
        stamp = ros_io.s_to_stamp(t)
        frame = self.s.frame_id
        pose = self._pose_msg  # filled in and sent each step
        ros_io.set_stamp(pose.header.stamp, t)
        pose.pose.position.x, pose.pose.position.y = (float(v) for v in self.obs["pose"])
        if self.listeners["range"]:
            scan = LaserScan()
            scan.header.stamp, scan.header.frame_id = stamp, frame
            n = len(self.obs["ranges"])
            scan.angle_min, scan.angle_increment = 0.0, 2 * math.pi / max(n, 1)
            scan.angle_max = scan.angle_increment * (n - 1)
            scan.range_min = 0.0
            scan.range_max = float(self.world.params.beam_range * self.world.unit)
            scan.ranges = [float(v) for v in self.obs["ranges"]]
            self.range_pub.publish(scan)
        if self.wrench_pub is not None:
            w = self._wrench_msg
            ros_io.set_stamp(w.header.stamp, t)
            fx, fy, mz = (float(v) for v in self.obs["wrench"])
            w.wrench.force.x, w.wrench.force.y, w.wrench.torque.z = fx, fy, mz
            self.wrench_pub.publish(w)
        self.pose_pub.publish(pose)  # last: the planner's tick waits for the pose

    def _on_reset(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        """Reset the world. In lock-step the new observation opens a new period, so every
        observation stamped after the last commanded period is one of the new trial."""
        self.obs, _ = self.world.reset()
        self.cmd = (0.0, 0.0)
        if self.real is not None:
            self.real.reset()
            self.obs = self.real.observation(self._range_wanted())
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
