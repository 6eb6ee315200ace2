"""The ``tdavq_planner`` node: TD-AVQ online, one learner step per control tick.

Thin over the core: messages become numpy arrays once, the task turns them into (state, reward,
terminal, bumped), the learner (the same object the headless runner drives) gives the action, the
action becomes a constant-speed planar velocity. No simulator import: any driver that speaks the
topic contract (``pose``, ``range``, ``wrench`` in, ``cmd_vel`` out, a Trigger reset service) can
stand in for the sim.

Trials: the first starts on the first valid observation (where the robot is); a trial ends on the
task's terminal condition or at ``run.max_steps``; the planner then stops the robot, ends the
trial (merging every ``run.merge_every`` trials and on request), calls the reset service and
starts the next trial on the first observation that arrives after the reset.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import LaserScan
from std_msgs.msg import ColorRGBA, Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from tdavq_ros.core import LearnerConfig, TDLearner, load, save
from tdavq_ros.core.config import CHOICES
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.run_config import RunConfig, config_dir, read_params
from tdavq_ros.training.tasks import TaskParams

#: Node-level parameters: name -> (default, description, lo, hi)
NODE_PARAMS: dict[str, tuple[Any, str, float | None, float | None]] = {
    "task_file": (
        "",
        "task parameter file (config/*.yaml) whose planner section gives the "
        "defaults; empty = the installed open_maze.yaml",
        None,
        None,
    ),
    "control_rate": (10.0, "control loop rate (Hz): one learner step per tick", 0.1, 10000.0),
    "speed": (0.0, "commanded speed (m/s); 0 = one task step per control period", 0.0, 100.0),
    "stamped": (True, "publish geometry_msgs/TwistStamped (false: plain Twist)", None, None),
    "frame_id": ("map", "frame the pose/wrench must be in (others are rejected)", None, None),
    "input_timeout": (
        1.0,
        "s (wall clock) of silence on a needed input before stopping",
        0.001,
        3600.0,
    ),
    "stale_after": (
        0.0,
        "s: reject messages whose stamp is older than this (0 = off)",
        0.0,
        3600.0,
    ),
    "reset_service": ("/tdavq_sim/reset", "std_srvs/Trigger called between trials", None, None),
    "checkpoint": ("", "learner checkpoint (.npz) to continue from", None, None),
    "save_path": ("tdavq_checkpoint.npz", "where ~/save and the end of a run write", None, None),
    "max_trials": (
        0,
        "stop learning after this many trials (0 = run.trials; -1 = never)",
        -1,
        10**9,
    ),
    "exit_when_done": (
        False,
        "shut the node down after max_trials (for scripted runs)",
        None,
        None,
    ),
    "snapshot_every": (1, "publish ~/snapshot and ~/codebook every N trials", 1, 10**9),
    "seed": (0, "learner random seed", 0, 2**31 - 1),
}

#: Descriptions of the task-file groups' parameters (learner.*, task.*, run.*, grid.*).
FILE_DOCS: dict[str, str] = {
    "learner.kind": "tdavq (adaptive codebook) or grid (uniform-grid control)",
    "learner.chi": "accReward threshold chi for appending a codeword",
    "learner.delta": "minimum resolution delta (scaled units)",
    "learner.rho": "merge threshold rho on the Q-profile difference",
    "learner.alpha": "TD step size alpha",
    "learner.gamma": "discount gamma",
    "learner.lam": "trace decay lambda",
    "learner.q_init": "initial action value",
    "learner.epsilon_start": "epsilon at trial 0",
    "learner.epsilon_end": "epsilon after the decay",
    "learner.epsilon_decay_trials": "trials over which epsilon decays",
    "run.trials": "trials in a run",
    "run.max_steps": "step limit of a trial",
    "run.merge_every": "merge the codebook every N trials (0 = never)",
}


class Planner(Node):
    """TD-AVQ planner: pose/range/wrench in, cmd_vel out, merge/save services."""

    def __init__(self) -> None:
        super().__init__("tdavq_planner")
        self.cfg, self.p = self._declare_and_validate()
        self.task = self.cfg.make_task()
        self.agent = self._make_agent()
        self.period = 1.0 / self.p["control_rate"]
        speed = self.p["speed"] or self.cfg.task.step * self.cfg.task.unit / self.period
        self.speed = speed
        self.max_trials = {0: self.cfg.trials, -1: 0}.get(
            self.p["max_trials"], self.p["max_trials"]
        )
        # latest accepted inputs
        self.latest: dict[str, np.ndarray] = {}
        self.stamp: dict[str, float] = {}
        self.heard: dict[str, float] = {}  # wall-clock time of the last accepted message
        self.seq = 0  # complete observations seen (for "a new observation after the reset")
        self.rejected = {"nan": 0, "frame": 0, "stale": 0}
        # trial state machine: idle (waiting for input) -> run -> resetting -> run ...
        self.state = "idle"
        self.need_seq = 0
        self.done = False
        self.pending_merge: list[Future] = []
        self.results: list[list[float]] = []
        self.trial_return = 0.0
        # loop statistics
        self.tick_times: deque[float] = deque(maxlen=2000)
        self.latencies: deque[float] = deque(maxlen=2000)
        self.missed = 0
        self.ticks = 0
        self.silent: list[str] = []
        self.last_obs_wall = 0.0

        stamped = self.p["stamped"]
        log = self.get_logger()
        self.cmd_pub = self.create_publisher(
            TwistStamped if stamped else Twist,
            "cmd_vel",
            ros_io.COMMAND_QOS,
            event_callbacks=ros_io.warn_only_pub(log, "cmd_vel"),
        )
        self.lockstep = self._sim_time()
        self.last_tick = -1.0
        qos = ros_io.LOCKSTEP_QOS if self.lockstep else ros_io.SENSOR_QOS
        subs = {
            "pose": (PoseStamped, ros_io.pose_xy),
            "wrench": (WrenchStamped, ros_io.wrench_planar),
            "range": (LaserScan, ros_io.scan_ranges),
        }
        for name in self.task.needs:
            mtype, conv = subs[name]
            self.create_subscription(
                mtype,
                name,
                self._on_input(name, conv),
                qos,
                event_callbacks=ros_io.warn_only_sub(log, name),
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
        # its own callback group: a merge during a trial awaits the trial's end, and the control
        # loop (default group) must keep running meanwhile
        self.create_service(
            Trigger, "~/merge", self._on_merge, callback_group=MutuallyExclusiveCallbackGroup()
        )
        self.create_service(Trigger, "~/save", self._on_save)
        self.reset_client = self.create_client(Trigger, self.p["reset_service"])
        if self.lockstep:
            # one tick per observation of a new clock period (see _on_input); a wall-clock
            # watchdog publishes zero if the sim goes silent
            self.create_timer(
                min(self.p["input_timeout"] / 2, 0.5),
                self._watchdog,
                clock=rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME),
            )
        else:
            self.create_timer(self.period, self._tick)
        self.create_timer(
            1.0,
            self._diagnostics,
            clock=rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME),
        )
        self.get_logger().info(
            f"task {self.cfg.task.kind} ({self.cfg.path}), {self.agent.kind} learner with "
            f"{self.agent.n_cells} cells, {self.p['control_rate']} Hz, speed {speed:.3g} m/s, "
            f"inputs {', '.join(self.task.needs)}; waiting for input"
        )

    # -- parameters ----------------------------------------------------------------------------
    def _sim_time(self) -> bool:
        return bool(self.get_parameter("use_sim_time").value)

    def _declare_and_validate(self) -> tuple[RunConfig, dict[str, Any]]:
        p: dict[str, Any] = {}
        _, doc, _, _ = NODE_PARAMS["task_file"]
        p["task_file"] = self.declare_parameter(
            "task_file", "", ros_io.descriptor("task_file", doc, "")
        ).value
        path = Path(p["task_file"]) if p["task_file"] else config_dir() / "open_maze.yaml"
        defaults = read_params(path, "tdavq_planner")
        for name, (default, doc, lo, hi) in NODE_PARAMS.items():
            if name != "task_file":
                default = defaults.get(name, default)  # the task file may set node defaults
                p[name] = self.declare_parameter(
                    name, default, ros_io.descriptor(name, doc, default, lo, hi)
                ).value
        values: dict[str, Any] = {}
        # every learner/task option is a parameter, with the file's value or the code default
        full = {
            f"learner.{k}": v
            for k, v in LearnerConfig().to_dict().items()
            if k not in ("dim", "n_actions", "scale")
        }
        full.update(
            {
                f"task.{f.name}": getattr(TaskParams(), f.name)
                for f in dataclasses.fields(TaskParams)
                if f.name != "extra"
            }
        )
        full["learner.kind"] = "tdavq"
        full.update({k: v for k, v in defaults.items() if k not in NODE_PARAMS})
        for key, default in full.items():
            if isinstance(default, tuple):  # ROS parameters hold lists, not tuples
                full[key] = [float(x) for x in default]
        for key, default in full.items():
            doc = FILE_DOCS.get(key) or _choice_doc(key) or f"{key} (see README)"
            values[key] = self.declare_parameter(
                key, default, ros_io.descriptor(key, doc, default)
            ).value
        for key, v in values.items():
            if isinstance(v, (list, tuple)):
                values[key] = list(v)
        unknown = sorted(
            set(getattr(self, "_parameter_overrides", {})) - set(values) - set(p) - {"use_sim_time"}
        )
        if unknown:
            raise ValueError(f"unknown parameter(s): {', '.join(unknown)}")
        cfg = RunConfig.from_params(values, path)  # ValueError names the bad parameter
        if p["checkpoint"] and not Path(p["checkpoint"]).is_file():
            raise ValueError(f"checkpoint: no such file {p['checkpoint']!r}")
        return cfg, p

    def _make_agent(self) -> TDLearner:
        if self.p["checkpoint"]:
            agent = load(self.p["checkpoint"], expect=self.cfg.learner)
            self.get_logger().info(
                f"continuing from {self.p['checkpoint']}: trial "
                f"{agent.trial}, {agent.n_cells} cells"
            )
            return agent
        return self.cfg.make_agent(self.p["seed"])

    # -- inputs --------------------------------------------------------------------------------
    def _on_input(self, name: str, conv: Any):
        frame = self.p["frame_id"]
        stale = self.p["stale_after"]

        def cb(msg: Any) -> None:
            if name != "range" and msg.header.frame_id != frame:
                self.rejected["frame"] += 1
                return
            v = conv(msg)
            if not ros_io.finite(v) and name != "range":
                self.rejected["nan"] += 1
                return
            st = ros_io.stamp_to_s(msg.header.stamp)
            if stale > 0.0:
                now = self.get_clock().now().nanoseconds * 1e-9
                if now - st > stale:
                    self.rejected["stale"] += 1
                    return
            self.latest[name] = v
            self.stamp[name] = st
            self.heard[name] = time.monotonic()
            self.last_obs_wall = time.perf_counter()
            if all(k in self.latest for k in self.task.needs) and all(
                self.stamp[k] == st for k in self.task.needs
            ):
                self.seq += 1
                if self.lockstep and st > self.last_tick:
                    # lock-step: the sim advanced the clock by one control period and this is
                    # that period's complete observation, so this is the control tick
                    self.last_tick = st
                    self._count_tick()
                    self.silent = []
                    self._step(st)

        return cb

    def _obs(self) -> dict[str, np.ndarray]:
        return {k: self.latest[k] for k in self.task.needs}

    # -- control loop --------------------------------------------------------------------------
    def _count_tick(self) -> None:
        w = time.perf_counter()
        if self.tick_times and not self.lockstep and w - self.tick_times[-1] > 1.5 * self.period:
            self.missed += int((w - self.tick_times[-1]) / self.period - 0.5)
        self.tick_times.append(w)
        self.ticks += 1

    def _tick(self) -> None:
        """Real-time control tick (a timer at control_rate on the node's clock)."""
        self._count_tick()
        self._check_silence()
        self._step(self.get_clock().now().nanoseconds * 1e-9)

    def _check_silence(self) -> None:
        wall = time.monotonic()
        self.silent = [
            k for k in self.task.needs if wall - self.heard.get(k, -1e9) > self.p["input_timeout"]
        ]

    def _watchdog(self) -> None:
        """Lock-step: ticks come with the observations; stop if they stop coming."""
        self._check_silence()
        if self.silent:
            self._publish(-1, self.get_clock().now().nanoseconds * 1e-9)

    def _step(self, now: float) -> None:
        """One control tick: learn from the latest observation, command the next action."""
        u = -1
        if self.done or self.silent or self.state == "resetting":
            pass
        elif self.state == "idle":
            if all(k in self.latest for k in self.task.needs) and self.seq > self.need_seq:
                u = self.agent.start_trial(self.task.reset(self._obs()))
                self.trial_return = 0.0
                self.state = "run"
        else:
            x, g, terminal, bumped = self.task.step(self._obs())
            self.trial_return += g
            u = self.agent.step(g, x, terminal, bumped)
            if terminal or self.agent.trial_steps >= self.cfg.max_steps:
                self._end_trial(success=terminal)
                u = -1
        self._publish(u, now)

    def _publish(self, u: int, now: float) -> None:
        vx = vy = 0.0
        if u >= 0:
            dx, dy = self.task.command(u)
            vx, vy = dx * self.speed, dy * self.speed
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

    def _end_trial(self, success: bool) -> None:
        a = self.agent
        steps = a.trial_steps
        a.end_trial()
        merged = ""
        if (self.cfg.merge_every and a.trial % self.cfg.merge_every == 0) or self.pending_merge:
            before, after = a.merge() if hasattr(a, "merge") else (a.n_cells, a.n_cells)
            merged = f", merged {before} -> {after} cells"
            for f in self.pending_merge:
                f.set_result((before, after))
            self.pending_merge = []
        row = [
            a.trial,
            steps,
            self.trial_return,
            float(success),
            a.n_cells,
            a.config.epsilon(a.trial - 1),
        ]
        self.results.append(row)
        self.trial_pub.publish(ros_io.trial_msg(row))
        if a.trial % self.p["snapshot_every"] == 0:
            self._publish_codebook()
        if a.trial % 100 == 0 or merged:
            ok = np.mean([r[3] for r in self.results[-100:]])
            self.get_logger().info(
                f"trial {a.trial}: success over last 100 {ok:.0%}, "
                f"{a.n_cells} cells, eps {a.epsilon:.2f}{merged}"
            )
        if self.max_trials and a.trial >= self.max_trials:
            self.done = True
            path = save(a, self.p["save_path"])
            self.get_logger().info(f"done after {a.trial} trials; checkpoint {path}")
            self._publish_codebook()
            if self.p["exit_when_done"]:
                raise SystemExit(0)
            return
        self.state = "resetting"
        self._call_reset()

    def _call_reset(self) -> None:
        if not self.reset_client.service_is_ready():
            self.get_logger().warn(
                f"reset service {self.p['reset_service']} not available; retrying",
                throttle_duration_sec=5.0,
            )
            self.create_timer(0.2, self._retry_reset_once)
            return
        fut = self.reset_client.call_async(Trigger.Request())
        fut.add_done_callback(self._on_reset_done)

    def _retry_reset_once(self) -> None:
        for t in list(self.timers):
            if t.callback == self._retry_reset_once:
                self.destroy_timer(t)
        self._call_reset()

    def _on_reset_done(self, fut: Future) -> None:
        res = fut.result()
        if res is None or not res.success:
            self.get_logger().warn(f"reset failed: {getattr(res, 'message', 'no answer')}")
        self.need_seq = self.seq  # start on an observation newer than this answer
        self.state = "idle"

    # -- services ------------------------------------------------------------------------------
    async def _on_merge(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        if not hasattr(self.agent, "merge"):
            resp.success, resp.message = False, "the grid learner has no codebook to merge"
            return resp
        if self.state == "run":
            fut = Future()
            self.pending_merge.append(fut)
            before, after = await fut
            when = "at the end of the trial"
        else:
            before, after = self.agent.merge()
            self._publish_codebook()
            when = "now"
        resp.success = True
        resp.message = f"merged {when}: cells before {before}, after {after}"
        return resp

    def _on_save(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:
            path = save(self.agent, self.p["save_path"])
            resp.success, resp.message = True, f"saved {path} ({self.agent.n_cells} cells)"
        except OSError as e:
            resp.success, resp.message = False, f"save failed: {e}"
        return resp

    # -- outputs for people and bags -------------------------------------------------------------
    def _publish_codebook(self) -> None:
        a = self.agent
        cw = np.asarray(a.codewords)
        q = np.asarray(a.q)
        self.snapshot_pub.publish(ros_io.snapshot_msg(cw, q, self.agent.config.scale))
        frame = self.p["frame_id"]
        stamp = self.get_clock().now().to_msg()
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = frame
        pts = Marker(ns="codewords", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
        arrows = Marker(ns="greedy", id=1, type=Marker.LINE_LIST, action=Marker.ADD)
        for m in (pts, arrows):
            m.header.frame_id, m.header.stamp = frame, stamp
            m.pose.orientation.w = 1.0
        size = 0.3 * self.cfg.task.step * self.cfg.task.unit
        pts.scale.x = pts.scale.y = pts.scale.z = size
        arrows.scale.x = size / 4
        arrows.color = ColorRGBA(r=0.1, g=0.1, b=0.1, a=1.0)
        from geometry_msgs.msg import Point

        greedy = q.argmax(axis=1) if len(q) else []
        for c, g in zip(cw, greedy):
            x, y = float(c[0]), float(c[1])
            pts.points.append(Point(x=x, y=y))
            r, gg, b = _COLOURS[int(g) % len(_COLOURS)]
            pts.colors.append(ColorRGBA(r=r, g=gg, b=b, a=1.0))
            dx, dy = self.task.command(int(g))
            arrows.points += [Point(x=x, y=y), Point(x=x + dx * 2 * size, y=y + dy * 2 * size)]
        self.codebook_pub.publish(MarkerArray(markers=[clear, pts, arrows]))

    def _diagnostics(self) -> None:
        a = self.agent
        periods = np.diff(np.asarray(self.tick_times)) if len(self.tick_times) > 2 else []
        rate = 1.0 / np.mean(periods) if len(periods) else 0.0
        lat = np.asarray(self.latencies) * 1e3

        def kv(**kw: Any) -> list[KeyValue]:
            return [KeyValue(key=k, value=str(v)) for k, v in kw.items()]

        ok, warn = DiagnosticStatus.OK, DiagnosticStatus.WARN
        loop = DiagnosticStatus(
            name="tdavq_planner: control loop",
            hardware_id="tdavq",
            level=ok if not self.missed or self.lockstep else warn,
            message=f"{rate:.1f} Hz",
            values=kv(
                target_rate=self.p["control_rate"],
                achieved_rate=f"{rate:.2f}",
                ticks=self.ticks,
                missed_ticks=self.missed,
                latency_p50_ms=f"{np.percentile(lat, 50):.3f}" if len(lat) else "nan",
                latency_p99_ms=f"{np.percentile(lat, 99):.3f}" if len(lat) else "nan",
            ),
        )
        succ = np.mean([r[3] for r in self.results[-100:]]) if self.results else 0.0
        book = DiagnosticStatus(
            name="tdavq_planner: learner",
            hardware_id="tdavq",
            level=ok,
            message=f"trial {a.trial}, {a.n_cells} cells",
            values=kv(
                trial=a.trial,
                cells=a.n_cells,
                epsilon=f"{a.epsilon:.3f}",
                state=self.state,
                success_last100=f"{succ:.3f}",
                done=self.done,
            ),
        )
        inputs = DiagnosticStatus(
            name="tdavq_planner: inputs",
            hardware_id="tdavq",
            level=warn if self.silent else ok,
            message=f"silent: {', '.join(self.silent)} (zero velocity)" if self.silent else "ok",
            values=kv(
                **{f"rejected_{k}": v for k, v in self.rejected.items()},
                silent=",".join(self.silent),
            ),
        )
        arr = DiagnosticArray(status=[loop, book, inputs])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)


_COLOURS = [
    (0.55, 0.83, 0.78),
    (0.99, 0.71, 0.38),
    (0.75, 0.73, 0.85),
    (0.98, 0.50, 0.45),
    (0.50, 0.69, 0.83),
    (0.70, 0.87, 0.41),
    (0.99, 0.80, 0.90),
    (0.85, 0.85, 0.85),
]


def _choice_doc(key: str) -> str:
    name = key.split(".", 1)[-1]
    if key.startswith("learner.") and name in CHOICES:
        return f"{name}: one of {', '.join(CHOICES[name])} (README: Options)"
    return ""


def main(args: list[str] | None = None) -> int:
    def stop(node: Planner) -> None:
        if node.context.ok():  # after Ctrl-C the context is gone; drivers time out anyway
            node._publish(-1, node.get_clock().now().nanoseconds * 1e-9)  # leave it stopped

    return ros_io.run_node(Planner, "tdavq_planner", args, on_exit=stop)


if __name__ == "__main__":
    sys.exit(main())
