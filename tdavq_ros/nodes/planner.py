"""The ``tdavq_planner`` node: TD-AVQ online, a managed (lifecycle) node.

The node holds a ROS-free ``OnlineSession`` (``training/online.py``) and does only what needs
ROS: it declares the parameters (from the schema), converts messages to numpy once, passes them
to the session, publishes the velocity the session answers, runs the lifecycle, and offers the
``~/merge``, ``~/save`` and ``~/continue`` services. No simulator import: any driver that speaks
the topic contract (``pose``, ``wrench`` in, ``cmd_vel`` out, a Trigger reset service, a person,
or nothing between trials) can stand in for the sim.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future
from sensor_msgs.msg import LaserScan
from std_srvs.srv import Trigger

from tdavq_ros.nodes import inputs, ros_io
from tdavq_ros.nodes.planner_outputs import PlannerOutputs
from tdavq_ros.nodes.planner_params import (
    apply_changes,
    check_changes,
    declare,
    overridden,
    read,
)
from tdavq_ros.training.motion import DIFFERENTIAL, STOP, Cmd
from tdavq_ros.training.online import OnlineSession
from tdavq_ros.training.online_status import Hooks, throttled

STEADY = rclpy.clock.ClockType.STEADY_TIME
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
#: input name -> (message type, converter) for each pose_type
INPUTS = {
    "pose": {
        "pose": (PoseStamped, inputs.pose_in),
        "odometry": (Odometry, inputs.odometry_in),
        "pose_with_covariance": (PoseWithCovarianceStamped, inputs.pose_cov_in),
    },
    "wrench": (WrenchStamped, inputs.wrench_in),
    "range": (LaserScan, inputs.scan_in),
    "map_pose": (PoseWithCovarianceStamped, inputs.pose_cov_in),
}


class Planner(LifecycleNode):
    """TD-AVQ planner: pose/wrench in, cmd_vel out; merge/save/continue services.
    Unconfigured: parameters only. Configure: validate them, open the session (or resume),
    make the endpoints. Active: commands and learning. Inactive: zero velocity, learning paused
    (the open trial aborted), everything kept. Cleanup / shutdown: a final checkpoint.
    ``autostart`` (default) configures and activates at once."""

    def __init__(self, **node_kwargs: Any) -> None:
        """``node_kwargs`` go to ``rclpy.node.Node`` (a context, parameter overrides, ...)."""
        super().__init__("tdavq_planner", **node_kwargs)
        self.task_path: Path
        self.file_keys: list[str]
        # a bad task file: ValueError, exit 2
        self.task_path, self.file_keys, self.file_values = declare(self)
        self.session: OnlineSession | None = None
        self.configure_error = ""
        self.lockstep = False
        self.sim_time = False  # use_sim_time without lockstep: a free-running /clock
        self.clock_seen = -1.0  # sim time at the last clock watch (free-running sim time)
        self.entities: list[Any] = []
        self.topics: dict[str, str] = {}  # input/output -> resolved topic (in /diagnostics)
        self.out: PlannerOutputs | None = None
        self.reset_client: Any = None
        # run-time changes: validated when set, applied after (demo_nodes_py's pattern)
        self.add_on_set_parameters_callback(lambda ps: check_changes(ps, self.session))
        self.add_post_set_parameters_callback(
            lambda ps: apply_changes(ps, self.session, self.get_logger().info)
        )
        if self.get_parameter("autostart").value:
            if self.trigger_configure() != SUCCESS:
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
            if self.session is not None:
                self.session.trainer.close()
                self.session = None
            return FAILURE
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.session.activate()
        super().on_activate(state)
        self.get_logger().info(f"active at trial {self.session.agent.trial}")
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._publish(STOP, self._now())  # the last command: stop
        if self.session.deactivate():
            self.get_logger().info(f"deactivated: trial {self.session.agent.trial} aborted")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.finish()
        self._destroy_endpoints()
        self.session = None
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.session is not None:
            if self.session.active:
                self._publish(STOP, self._now())
                self.session.deactivate()
            self.finish()
            self._destroy_endpoints()
            self.session = None
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.session is not None:
            self.session.active = False
            self.finish()
        return SUCCESS

    def finish(self) -> None:
        """On shutdown: every finished trial on disk, the log closed."""
        if self.session is not None:
            self.session.finish()

    def _configure(self) -> None:
        cfg, s = read(self, self.task_path, self.file_keys)
        log = self.get_logger()
        sim_time = bool(self.get_parameter("use_sim_time").value)
        if s.lockstep and not sim_time:
            raise ValueError(
                "lockstep: true needs use_sim_time: true (the sim's /clock is the lock-step's time)"
            )
        self.lockstep, self.sim_time = s.lockstep, sim_time and not s.lockstep
        self.reset_client = self.create_client(Trigger, s.reset_service)
        frame = s.base_frame if s.drive == DIFFERENTIAL else s.frame_id
        self.out = PlannerOutputs(self, s.stamped, frame, s.frame_id)
        hooks = Hooks(
            trial=self.out.trial,
            codebook=lambda: self.out.codebook(self.session.agent, self.session.task),
            done=self._done,
            decision=self.out.decision,
            info=log.info,
            # each kind of message at most every 5 s; a lambda each, so that rclpy sees two
            # call sites (it refuses one call site logging at two severities)
            warn=throttled(lambda m: log.warn(m), 5.0),
            error=throttled(lambda m: log.error(m), 5.0),
        )
        self.session = OnlineSession(
            cfg,
            s,
            lockstep=self.lockstep,
            sim_time=self.sim_time,
            wall=self._now if self.sim_time else time.monotonic,
            call_reset=self._call_reset,
            cancel_reset=self.reset_client.remove_pending_request,
            hooks=hooks,
        )
        self._make_endpoints(s)
        a, lim = self.session.agent, self.session.motion.limits
        clock = "lock-step" if self.lockstep else "sim time" if self.sim_time else "real time"
        scan = (
            f", a scan on range (stop_distance {s.stop_distance:g} m)"
            if self.session.scanning
            else ""
        )
        if s.map_pose:
            scan += f", the pose composed with a localiser's on map_pose (in {s.frame_id})"
        # where the task came from: the file, or parameters (a --params-file, -p) over it
        over = overridden(self, self.file_keys, self.file_values)
        source = f"{len(over)} parameters over {cfg.path}" if over else cfg.path
        log.info(
            f"task {cfg.task.kind} ({source}), {a.kind} learner with {a.n_cells} cells at "
            f"trial {a.trial}, {s.drive} drive, commands at {s.control_rate} Hz of {clock}, "
            f"moves of {lim.step:.3g} m at {lim.speed:.3g} m/s (stall_time "
            f"{lim.stall_time:.3g} s, halt_time {lim.halt:.3g} s, step_timeout "
            f"{lim.step_timeout:.3g} s), inputs "
            f"{', '.join(self.session.task.needs)}{scan}, reset_mode {s.reset_mode}"
        )

    def _make_endpoints(self, s: Any) -> None:
        log, session = self.get_logger(), self.session
        qos = ros_io.LOCKSTEP_QOS if self.lockstep else ros_io.sensor_qos(s.input_depth)
        names = (*session.task.needs, *(("range",) if session.scanning else ()),
                 *(("map_pose",) if s.map_pose else ()))  # fmt: skip
        for name in names:
            mtype, conv = INPUTS[name][s.pose_type] if name == "pose" else INPUTS[name]
            events = ros_io.warn_only_sub(log, name)
            # a localiser's pose is latched (AMCL: reliable, transient local, depth 1): its
            # first one, sent before the planner was up, is received
            q = ros_io.LATCHED_QOS if name == "map_pose" else qos
            sub = self.create_subscription(
                mtype, name, self._input(name, conv), q, event_callbacks=events
            )
            self.entities.append(sub)
            self.topics[name] = sub.topic_name
        self.topics["cmd_vel"] = self.out.cmd.topic_name
        steady = rclpy.clock.Clock(clock_type=STEADY)
        watch = min(s.input_timeout / 2, 0.5)
        self.entities += [
            *self.out.entities,
            self.reset_client,
            self.create_service(Trigger, "~/merge", self._on_merge),
            self.create_service(Trigger, "~/save", self._on_save),
            self.create_service(Trigger, "~/continue", self._on_continue),
            # lock-step: one tick per observation of a new clock period (the session's
            # on_input), and a wall-clock watchdog stops the robot if the sim goes silent
            self.create_timer(watch, self._guarded(self._watchdog), clock=steady)
            if self.lockstep
            # real time: the system clock; free-running sim time: the ROS clock (/clock)
            else self.create_timer(1.0 / s.control_rate, self._guarded(self._tick)),
            self.create_timer(0.05, self._guarded(session.trials.poll_reset), clock=steady),
            self.create_timer(1.0, self._guarded(self._diagnostics), clock=steady),
        ]
        self.watch_period = watch
        if self.sim_time:  # a /clock that stops stops the timers: stop the robot by wall time
            self.entities.append(
                self.create_timer(watch, self._guarded(self._clock_watch), clock=steady)
            )

    def _destroy_endpoints(self) -> None:
        ros_io.destroy_entities(self, self.entities)
        self.entities = []

    # -- callbacks -------------------------------------------------------------------------------
    def _guarded(self, fn: Any) -> Any:
        """A callback that cannot take the node down: a failure is counted by the session and
        the robot is commanded zero."""

        def run(*args: Any) -> Any:
            try:
                return fn(*args)
            except Exception as e:
                if self.session is not None:
                    self.session.fault(getattr(fn, "__name__", "callback"), e)
                try:
                    self._publish(STOP, self._now())
                except Exception:  # the stop itself failed: nothing more to do here
                    pass
                return None

        return run

    def _now(self) -> float:
        """The node's clock (s): sim time with use_sim_time; else ROS time, which is the
        system clock (read directly: the rclpy Time object costs more than the rest of a
        tick)."""
        if self.lockstep or self.sim_time:
            return self.get_clock().now().nanoseconds * 1e-9
        return time.time()

    def _input(self, name: str, conv: Any) -> Any:
        def on_message(msg: Any) -> None:
            st = ros_io.stamp_to_s(msg.header.stamp)
            v = self.session.on_input(name, msg.header.frame_id, conv(msg), st, self._now())
            if v is not None:  # a lock-step tick: the command is stamped with its period
                self._publish(v, st)

        return self._guarded(on_message)

    def _tick(self) -> None:
        now = self._now()
        v = self.session.tick(now)
        if v is not None:
            self._publish(v, now)

    def _watchdog(self) -> None:
        if self.session.active and self.session.check_silence():
            self._publish(STOP, self._now())

    def _clock_watch(self) -> None:
        """Free-running sim time: a /clock that has not moved since the last watch stopped the
        control timer with it; command zero (once) and say so in /diagnostics."""
        now, stats = self._now(), self.session.stats
        if now == self.clock_seen and self.session.active:
            if not stats.clock_stopped:
                self._publish(STOP, now)
                self.get_logger().warn(
                    f"/clock has not moved for {self.watch_period:g} s (the simulator paused "
                    "or gone?): robot stopped"
                )
            stats.clock_stopped = True
        else:
            stats.clock_stopped = False
        self.clock_seen = now

    def _publish(self, v: Cmd, now: float) -> None:
        self.out.command(v, now)
        if v != STOP and self.session is not None:
            self.session.stats.sent()

    def _call_reset(self) -> Future | None:
        if not self.reset_client.service_is_ready():
            return None
        fut = self.reset_client.call_async(Trigger.Request())
        fut.add_done_callback(self._guarded(self._reset_answered))
        return fut

    def _reset_answered(self, fut: Future) -> None:
        answer = self.session.reset_answered(fut)
        if answer is not None:  # lock-step: the period that waited for the reset
            self._publish(*answer)

    def _diagnostics(self) -> None:
        statuses = self.session.statuses()
        for st in statuses:  # which topics the inputs and commands are (a bag's analysis)
            if st.name == "inputs":
                st.values.update({f"topic_{k}": v for k, v in self.topics.items()})
        self.out.status(statuses)
        self.out.catch_up()  # the codebook's markers for a subscriber who joined since

    def _done(self) -> None:
        if self.get_parameter("exit_when_done").value:
            self.request_exit(0)

    def request_exit(self, code: int = 0) -> None:
        """End the node with ``code`` (``run_node`` gives it a clean stop of its executor)."""
        raise SystemExit(code)

    # -- services (answered at once: a request made during a trial is carried out at its end,
    # so every checkpoint and every merge is a trial boundary) -----------------------------------
    def _on_merge(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self.session.trials.merge_request()
        return resp

    def _on_save(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self.session.trials.save_request()
        return resp

    def _on_continue(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self.session.trials.operator_continue()
        return resp


def main(args: list[str] | None = None) -> int:
    def stop(node: Planner) -> None:
        try:  # a forced stop (a second signal) may have shut the context down
            if node.session is not None and node.session.active and node.context.ok():
                node._publish(STOP, node._now())  # leave it stopped
        finally:
            node.finish()

    return ros_io.run_node(Planner, "tdavq_planner", args, on_exit=stop)


if __name__ == "__main__":
    sys.exit(main())
