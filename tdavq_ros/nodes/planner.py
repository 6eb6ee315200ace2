"""The ``tdavq_planner`` node: TD-AVQ online, one learner step per control tick.

Thin over the ROS-free ``Trainer`` (the same object the headless runner drives): messages become
numpy arrays once, bad ones are rejected and counted by reason before the learner sees them, the
trainer gives the action, the action becomes a constant-speed planar velocity. No simulator
import: any driver that speaks the topic contract (``pose``, ``range``, ``wrench`` in, ``cmd_vel``
out, and a Trigger reset service, a person, or nothing between trials) can stand in for the sim.

Built for hours of robot time: the checkpoint and the trial log are written every ``save_every``
trials (off the control thread), ``resume`` continues a killed run; a silent input stops the
robot and aborts the running trial; a reset that does not answer is retried with back-off; a
callback that fails is counted and the robot stopped, and the node stays up.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future
from sensor_msgs.msg import LaserScan
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from tdavq_ros.nodes import ros_io
from tdavq_ros.nodes.input_gate import InputGate
from tdavq_ros.nodes.planner_loop import PlannerLoop
from tdavq_ros.nodes.planner_params import declare, trial_budget, validate
from tdavq_ros.nodes.planner_services import PlannerServices
from tdavq_ros.nodes.planner_trials import PlannerTrials
from tdavq_ros.training.session import npz_path, open_trainer
from tdavq_ros.training.trainer import Phase, Trainer

STEADY = rclpy.clock.ClockType.STEADY_TIME
OK_, FAIL = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class Planner(PlannerLoop, PlannerTrials, PlannerServices, LifecycleNode):
    """TD-AVQ planner, a managed (lifecycle) node: pose/range/wrench in, cmd_vel out;
    merge/save/continue services. Unconfigured: parameters only. Configure: validate them,
    build the task and the trainer (or resume), make the endpoints. Active: commands and
    learning. Inactive: zero velocity, learning paused (the open trial aborted), everything
    kept. Cleanup / shutdown: a final checkpoint. ``autostart`` (default) configures and
    activates at once, so ``ros2 run tdavq_ros planner`` just works."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (a context, parameter overrides, ...)."""
        super().__init__("tdavq_planner", **node_kwargs)
        self.task_path = declare(self)  # an unreadable task file: ValueError, exit 2
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.trainer: Trainer | None = None
        self.cfg = None
        self.active = False
        self.configure_error = ""
        self.entities: list[Any] = []
        # one lock around the trainer and the node's state: the control thread (control_loop
        # thread) and the executor's callbacks never interleave inside a step
        self.lock = threading.RLock()
        self._loop: threading.Thread | None = None
        self._loop_stop = threading.Event()
        self.control_loop = self.get_parameter("control_loop").value
        if self.get_parameter("autostart").value:
            if self.trigger_configure() != OK_:
                raise ValueError(self.configure_error)  # for `ros2 run`: the message, exit 2
            self.trigger_activate()

    # -- lifecycle -------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except (ValueError, OSError) as e:  # bad parameters, checkpoint, task file, save_path
            self.configure_error = str(e)
            self.get_logger().error(f"configure failed: {e}")
            self._destroy_endpoints()
            if self.trainer is not None:
                self.trainer.close()
                self.trainer = None
            return FAIL
        return OK_

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self.lock:
            self.active = True
            self.heard.clear()  # inputs must be heard anew before anything moves
            super().on_activate(state)
            if self.trainer.phase is Phase.RESETTING and not self.resets.active:
                self._begin_reset()  # a trial aborted while inactive: reset now that we may move
        if self.control_loop == "thread" and not self.lockstep:
            self._loop_stop.clear()
            self._loop = threading.Thread(target=self._run_loop, name="tdavq-control", daemon=True)
            self._loop.start()
        self.get_logger().info(f"active at trial {self.agent.trial}")
        return OK_

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        with self.lock:
            self._publish(-1, self._now())  # the last command: stop
            self.active = False
            if self.trainer.abort_trial():
                self.get_logger().info(f"deactivated: trial {self.agent.trial} aborted, paused")
            return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        self.finish()
        self._destroy_endpoints()
        self.trainer = None
        return OK_

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        if self.active:
            self._publish(-1, self._now())
            self.active = False
        if self.trainer is not None:
            self.finish()
            self._destroy_endpoints()
            self.trainer = None
        return OK_

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        self.active = False
        if self.trainer is not None:
            self.finish()
        return OK_

    def _configure(self) -> None:
        self.cfg, self.p = validate(self, self.task_path)
        self.task = self.cfg.make_task()
        self.period = 1.0 / self.p["control_rate"]
        self.speed = self.p["speed"] or self.cfg.task.step * self.cfg.task.unit / self.period
        # latest accepted inputs
        self.latest: dict[str, Any] = {}
        self.gate = InputGate(
            self.p["frame_id"], self.task.reject, self.p["stale_after"], self.p["max_future"]
        )
        self.heard: dict[str, float] = {}  # wall-clock time of the last accepted message
        self.seq = 0  # complete observations seen (for "a new observation after the reset")
        self.need_seq = 0
        self.stepped_seq = -1  # seq of the observation the last step used
        self.last_u = -1
        self.silent: list[str] = []
        self.last_obs_wall = 0.0
        # faults, resets, services
        self.faults = 0
        self.last_fault = ""
        self.last_fault_wall = -1e9
        self.pending_saves: list[Future] = []
        self.closing = False
        # loop statistics
        self.tick_times: deque[float] = deque(maxlen=2000)
        self.latencies: deque[float] = deque(maxlen=2000)
        self.missed = 0
        self.ticks = 0
        self.trainer = self._make_trainer()
        self.agent = self.trainer.agent
        self._make_endpoints()
        self.get_logger().info(
            f"task {self.cfg.task.kind} ({self.cfg.path}), {self.agent.kind} learner with "
            f"{self.agent.n_cells} cells at trial {self.agent.trial}, "
            f"{self.p['control_rate']} Hz, speed {self.speed:.3g} m/s, inputs "
            f"{', '.join(self.task.needs)}, reset_mode {self.p['reset_mode']}"
        )

    # -- set-up --------------------------------------------------------------------------------
    def _make_trainer(self) -> Trainer:
        p, cfg, log = self.p, self.cfg, self.get_logger()
        self.save_path = npz_path(p["save_path"])
        trainer = open_trainer(
            cfg,
            self.task,
            self.save_path,
            resume=p["resume"],
            checkpoint=p["checkpoint"],
            seed=p["seed"],
            max_trials=trial_budget(p["max_trials"], cfg),
            save_every=p["save_every"],
            on_error=self._on_save_error,
            info=log.info,
        )
        trainer.on_trial_end.append(self._after_trial)
        return trainer

    def _make_endpoints(self) -> None:
        log = self.get_logger()
        keep = self.entities.append
        self.cmd_pub = self.create_lifecycle_publisher(
            TwistStamped if self.p["stamped"] else Twist,
            "cmd_vel",
            ros_io.COMMAND_QOS,
            event_callbacks=ros_io.warn_only_pub(log, "cmd_vel"),
        )
        self.lockstep = bool(self.get_parameter("use_sim_time").value)
        self.last_tick = -1.0
        qos = ros_io.LOCKSTEP_QOS if self.lockstep else ros_io.SENSOR_QOS
        keep(self.cmd_pub)
        odom = self.p["pose_type"] == "odometry"
        subs = {
            "pose": (Odometry, ros_io.odometry_xy) if odom else (PoseStamped, ros_io.pose_xy),
            "wrench": (WrenchStamped, ros_io.wrench_planar),
            "range": (LaserScan, ros_io.scan_ranges),
        }
        for name in self.task.needs:
            mtype, conv = subs[name]
            keep(
                self.create_subscription(
                    mtype,
                    name,
                    self._on_input(name, conv),
                    qos,
                    event_callbacks=ros_io.warn_only_sub(log, name),
                )
            )
        quiet = ros_io.quiet_pub
        self.codebook_pub = self.create_publisher(
            MarkerArray, "~/codebook", ros_io.LATCHED_QOS, event_callbacks=quiet()
        )
        self.trial_pub = self.create_publisher(
            Float64MultiArray, "~/trial", ros_io.LOCKSTEP_QOS, event_callbacks=quiet()
        )
        self.snapshot_pub = self.create_publisher(
            Float64MultiArray, "~/snapshot", ros_io.LATCHED_QOS, event_callbacks=quiet()
        )
        self.diag_pub = self.create_publisher(
            DiagnosticArray, "/diagnostics", 10, event_callbacks=quiet()
        )
        # own callback groups: a merge or save during a trial awaits the trial's end, and the
        # control loop (default group) must keep running meanwhile
        group = MutuallyExclusiveCallbackGroup
        self.reset_client = self.create_client(Trigger, self.p["reset_service"])
        self.resets = self._make_reset_loop()
        steady = rclpy.clock.Clock(clock_type=STEADY)
        timeout = min(self.p["input_timeout"] / 2, 0.5)
        self.entities += [
            self.codebook_pub,
            self.trial_pub,
            self.snapshot_pub,
            self.diag_pub,
            self.create_service(Trigger, "~/merge", self._on_merge, callback_group=group()),
            self.create_service(Trigger, "~/save", self._on_save, callback_group=group()),
            self.create_service(Trigger, "~/continue", self._on_continue),
            self.reset_client,
            # lock-step: one tick per observation of a new clock period (see _on_input), and a
            # wall-clock watchdog stops the robot if the sim goes silent
            self.create_timer(timeout, self._guarded(self._watchdog), clock=steady)
            if self.lockstep
            else self._control_timer(),
            self.create_timer(0.05, self._guarded(self._poll_reset), clock=steady),
            self.create_timer(1.0, self._guarded(self._diagnostics), clock=steady),
        ]

    def _destroy_endpoints(self) -> None:
        ros_io.destroy_entities(self, self.entities)
        self.entities = []

    # -- faults ----------------------------------------------------------------------------------
    def _guarded(self, fn: Any) -> Any:
        """A callback that cannot take the node down: a failure is counted, logged (throttled),
        shown at ERROR in /diagnostics, and the robot is commanded zero."""

        lock = self.lock

        def run(*args: Any) -> Any:
            with lock:
                try:
                    return fn(*args)
                except Exception as e:
                    self._fault(fn.__name__, e)
                    return None

        return run

    def _fault(self, where: str, e: BaseException) -> None:
        self.faults += 1
        self.last_fault = f"{where}: {type(e).__name__}: {e}"
        self.last_fault_wall = time.monotonic()
        self.get_logger().error(
            f"callback failed ({self.faults} so far), robot stopped: {self.last_fault}",
            throttle_duration_sec=5.0,
        )
        try:
            self._publish(-1, self._now())
        except Exception:  # the stop itself failed: nothing more to do here
            pass

    def _on_save_error(self, message: str) -> None:  # called from the writer thread
        self.get_logger().error(message, throttle_duration_sec=10.0)

    # -- inputs --------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_input(self, name: str, conv: Any):
        needs, gate = self.task.needs, self.gate

        def cb(msg: Any) -> None:
            v = conv(msg)
            st = ros_io.stamp_to_s(msg.header.stamp)
            if not gate.check(name, msg.header.frame_id, v, st, self._now()):
                return
            self.latest[name] = v
            self.heard[name] = time.monotonic()
            self.last_obs_wall = time.perf_counter()
            stamps = gate.stamp
            if all(k in self.latest for k in needs) and all(stamps.get(k) == st for k in needs):
                self.seq += 1
                if self.lockstep and st > self.last_tick and self.active:
                    # lock-step: the sim advanced the clock by one control period and this is
                    # that period's complete observation, so this is the control tick
                    self.last_tick = st
                    self._count_tick()
                    self.silent = []
                    self._step(st)

        return self._guarded(cb)

    def _obs(self) -> dict[str, Any]:
        return {k: self.latest[k] for k in self.task.needs}

    # -- control loop --------------------------------------------------------------------------
    def _step(self, now: float) -> None:
        """One control tick: learn from the latest observation, command the next action."""
        u = -1
        ph = self.trainer.phase
        ready = all(k in self.latest for k in self.task.needs)
        # a trial starts only once the last one is on disk (its write is off the control path,
        # and the robot is still between trials): a kill then loses at most the running trial
        if ph is Phase.WAITING and (self.seq <= self.need_seq or self.trainer.saver.busy):
            ready = False
        if ph is Phase.RUNNING and self.p["fresh_only"] and self.seq == self.stepped_seq:
            # real time, no new observation since the last step: hold the command, learn
            # nothing (the same pose again would read as a blocked move)
            self._publish(self.last_u, now)
            return
        if ready and ph in (Phase.RUNNING, Phase.WAITING):
            try:
                u = self.trainer.observe(self._obs())
                self.stepped_seq = self.seq
            except ValueError as e:  # the learner refused the state: a rejection, not a fault
                self.gate.rejected["learner"] += 1
                self.get_logger().warn(f"state refused: {e}", throttle_duration_sec=5.0)
        self.last_u = u
        self._publish(u, now)

    def _publish(self, u: int, now: float) -> None:
        vx = vy = 0.0
        if u >= 0:
            dx, dy = self.task.command(u)
            speed = self.speed
            if self.p["max_speed"] > 0.0 and speed > self.p["max_speed"]:
                speed = self.p["max_speed"]
            vx, vy = dx * speed, dy * speed
        if self.p["stamped"]:
            msg = TwistStamped()
            msg.header.stamp = ros_io.s_to_stamp(now)
            msg.header.frame_id = self.p["frame_id"]
            msg.twist.linear.x, msg.twist.linear.y = vx, vy
        else:
            msg = Twist()
            msg.linear.x, msg.linear.y = vx, vy
        self.cmd_pub.publish(msg)
        if u >= 0 and self.last_obs_wall:
            self.latencies.append(time.perf_counter() - self.last_obs_wall)

    # -- the end ---------------------------------------------------------------------------------
    def finish(self) -> None:
        """On shutdown: stop the robot, keep every finished trial on disk, close the log."""
        tr = self.trainer
        if tr is None or self.closing:
            return
        self.closing = True
        tr.saver.flush()
        if tr.saver.saved_trial < self.agent.trial or self.pending_saves:
            tr.abort_trial()  # the open trial cannot be saved half-way; finished ones can
            tr.save_now()
        tr.close()


def main(args: list[str] | None = None) -> int:
    def stop(node: Planner) -> None:
        try:
            if node.active and node.context.ok():  # after Ctrl-C the context is gone
                node._publish(-1, node._now())  # leave it stopped
        finally:
            node.finish()

    return ros_io.run_node(Planner, "tdavq_planner", args, on_exit=stop)


if __name__ == "__main__":
    sys.exit(main())
