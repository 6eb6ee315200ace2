"""``tdavq demo``: the sim and the planner as separate ROS processes, recorded, then analysed.

The sim runs in lock-step (it publishes /clock; the planner uses sim time), so the run goes as fast
as messages go and every observation is used. DDS stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless you set it); your ``ROS_DOMAIN_ID`` is used
when set, so ``ros2 topic echo``/RViz/Foxglove on the same domain can watch. Ctrl-C stops all.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from tdavq_ros.training import run_config
from tdavq_ros.training.progress import bar as progress_bar
from tdavq_ros.training.progress import note
from tdavq_ros.training.settings import PlannerSettings

DEFAULT_TRIALS = {"open_maze": 600, "critical_maze": 2000, "peg_in_hole": 1500}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _start(module: str, ros_args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
    f = open(log, "w")
    return subprocess.Popen(
        [sys.executable, "-m", module, "--ros-args", *ros_args],
        env=env,
        stdout=f,
        stderr=subprocess.STDOUT,
    )


def _stop_all(procs: list[subprocess.Popen], timeout: float = 10.0) -> None:
    """SIGINT to every process at once, then SIGKILL whatever still runs after ``timeout``.
    A healthy node stops in well under a second; the planner's last checkpoint (a write with
    fsync) and the recorder's last flush can take seconds on a busy machine, and a kill before
    them loses the last trial (seen at 1.5 s beside two CPU-bound processes)."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    end = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(max(end - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


class Interrupt:
    """Ctrl-C and SIGTERM, caught as a flag the loops look at (an exception raised inside an
    executor's spin is not reliably seen; a flag always is)."""

    def __init__(self) -> None:
        self.signum = 0

    def __enter__(self) -> Interrupt:
        self._old = {s: signal.signal(s, self._set) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    def _set(self, signum: int, frame: Any) -> None:
        self.signum = signum

    def __bool__(self) -> bool:
        return bool(self.signum)


def run_demo(
    task: str = "open_maze",
    trials: int | None = None,
    out: str | None = None,
    record: bool = True,
    seed: int = PlannerSettings.seed,
    executor: str = PlannerSettings.executor,
) -> int:
    cfg = run_config.load(task)  # a bad task name or file stops here, with its name
    path = cfg.path
    name = path.stem
    trials = trials or DEFAULT_TRIALS.get(name, cfg.trials)
    out_dir = Path(out or f"runs/demo-{name}-{time.strftime('%Y%m%d-%H%M%S')}")
    ck = out_dir / "checkpoint.npz"
    bag = out_dir / "bag"
    for old in (ck, bag):  # checked before any node starts: an earlier run is never overwritten
        if old.exists():
            raise ValueError(f"--out {out_dir} holds an earlier demo ({old} exists): pick another")
    out_dir.mkdir(parents=True, exist_ok=True)
    env = _env()
    print(
        f"demo: {name}, {trials} trials, lock-step; ROS_DOMAIN_ID="
        f"{env.get('ROS_DOMAIN_ID', '0 (default)')}, discovery "
        f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']}; logs and results in {out_dir}/"
    )
    common = ["-p", f"task_file:={path}", "-p", f"seed:={seed}", "-p", f"executor:={executor}"]
    procs: dict[str, subprocess.Popen] = {}
    t0 = time.monotonic()
    with Interrupt() as stop:
        try:
            procs["sim"] = _start(
                "sim_bridge.sim_node", ["--params-file", str(path), *common, "-p",
                                        "mode:=lockstep"], out_dir / "sim.log", env,
            )  # fmt: skip
            if record:
                procs["recorder"] = _start(
                    "tdavq_ros.nodes.recorder",
                    ["-p", f"out:={bag}", "-p", f"executor:={executor}"],
                    out_dir / "recorder.log",
                    env,
                )
            procs["planner"] = _start(
                "tdavq_ros.nodes.planner",
                ["--params-file", str(path), *common, "-p", "use_sim_time:=true", "-p",
                 "lockstep:=true", "-p", f"max_trials:={trials}", "-p", "exit_when_done:=true",
                 "-p", f"save_path:={ck}",
                 # activated once the recorder hears its topics (_start_run)
                 "-p", "autostart:=false"],
                out_dir / "planner.log",
                env,
            )  # fmt: skip
            rc = _watch(procs, trials, env, record, executor, stop)
        finally:
            _stop_all([procs[k] for k in ("planner", "recorder", "sim") if k in procs])
    wall = time.monotonic() - t0
    if stop:
        print(f"\ndemo: interrupted after {wall:.0f} s; nodes stopped", file=sys.stderr)
        if record and (bag / "metadata.yaml").exists():
            print(f"demo: the bag so far is in {bag}/; analyse it with: tdavq analyze {bag}")
        return 130
    if rc != 0:
        for k in procs:
            log = out_dir / f"{k}.log"
            tail = log.read_text().strip().splitlines()[-5:] if log.exists() else []
            print(f"--- {k}.log (last lines)\n" + "\n".join(tail), file=sys.stderr)
        return rc
    print(f"demo: {wall:.0f} s wall time")
    if record and (bag / "metadata.yaml").exists():
        from tdavq_ros.bags.analysis import analyze

        an = analyze(bag, out_dir / "analysis")
        for line in (an / "summary.md").read_text().splitlines():
            if line.startswith("- "):
                print("  " + line[2:])
        print(f"demo: bag {bag}/, figures {an}/ (partition.png, success.png, ...), checkpoint {ck}")
    return 0


class Watcher:
    """The demo's own node: drives the planner's lifecycle and shows progress from ~/trial.
    Every wait ends early on an interrupt (``stop``) or when the planner process exits."""

    def __init__(self, procs: dict[str, subprocess.Popen], env: dict[str, str], executor: str,
                 stop: Interrupt) -> None:  # fmt: skip
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray

        from tdavq_ros.nodes.ros_io import LOCKSTEP_QOS, make_executor

        self.procs, self.stop = procs, stop
        self.ctx = Context()
        dom = env.get("ROS_DOMAIN_ID")
        rclpy.init(context=self.ctx, domain_id=int(dom) if dom else None,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)  # fmt: skip
        self.node = Node("tdavq_demo_watch", context=self.ctx)
        self.ex = make_executor(executor, self.ctx)
        self.ex.add_node(self.node)
        self.rows: list[list[float]] = []
        self.node.create_subscription(
            Float64MultiArray, "/tdavq_planner/trial", self._row, LOCKSTEP_QOS
        )

    def _row(self, m: Any) -> None:
        self.rows.append(list(m.data))

    def close(self) -> None:
        import rclpy

        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)

    def wait(self, cond: Any, timeout: float) -> bool:
        """Spin until ``cond()``; False on timeout, an interrupt, or the planner gone."""
        end = time.monotonic() + timeout
        while not cond():
            if self.stop or time.monotonic() >= end or self.procs["planner"].poll() is not None:
                return False
            self.ex.spin_once(timeout_sec=0.05)
        return True

    def transition(self, transition: int, timeout: float = 30.0) -> bool:
        """Ask the planner's lifecycle for a transition; False if refused or unanswered."""
        from lifecycle_msgs.srv import ChangeState

        cli = self.node.create_client(ChangeState, "/tdavq_planner/change_state")
        if not self.wait(cli.service_is_ready, timeout):
            return False
        req = ChangeState.Request()
        req.transition.id = transition
        fut = cli.call_async(req)
        return self.wait(fut.done, timeout) and fut.result() is not None and fut.result().success

    def recorder_hears_all(self) -> bool:
        """Every recorded topic that has a publisher now has the recorder's subscription."""
        from tdavq_ros.nodes.recorder import DEFAULT_TOPICS

        node = self.node
        for t in (x if x.startswith("/") else "/" + x for x in DEFAULT_TOPICS):
            if node.count_publishers(t) and not any(
                i.node_name == "tdavq_recorder" for i in node.get_subscriptions_info_by_topic(t)
            ):
                return False
        return True

    def start_run(self, record: bool) -> str:
        """Configure the planner, wait until the recorder hears its topics, then activate it
        (a bag that misses the first trials is what a fixed sleep gave on a fast run); why it
        could not, or ""."""
        from lifecycle_msgs.msg import Transition

        if not self.transition(Transition.TRANSITION_CONFIGURE):
            return "the planner did not configure (see planner.log)"
        if record and not self.wait(self.recorder_hears_all, 30.0):
            return "the recorder did not subscribe to the planner's topics within 30 s"
        if not self.transition(Transition.TRANSITION_ACTIVATE):
            return "the planner did not activate (see planner.log)"
        return ""


def _watch(procs: dict[str, subprocess.Popen], trials: int, env: dict[str, str], record: bool,
           executor: str, stop: Interrupt) -> int:  # fmt: skip
    """Start the run, then show progress from the planner's ~/trial until the planner exits
    (its exit code), a node fails, or an interrupt (130)."""
    w = Watcher(procs, env, executor, stop)
    bar = None
    try:
        why = w.start_run(record)
        if stop:
            return 130
        if why:
            print(f"demo: {why}", file=sys.stderr)
            return procs["planner"].poll() or 1
        bar = progress_bar(trials, "demo")
        while not stop:
            w.ex.spin_once(timeout_sec=0.1)
            rows = w.rows
            if rows and int(rows[-1][0]) > bar.n:
                last = rows[-100:]
                bar.update(int(rows[-1][0]) - bar.n)
                ok = sum(r[3] for r in last) / len(last)
                bar.set_postfix_str(f"success {ok:4.0%} cells {int(rows[-1][4]):4d}")
            for k, p in procs.items():
                if p.poll() is not None:
                    if k == "planner" and p.returncode == 0:
                        return 0
                    note(bar, f"demo: the {k} process stopped (exit {p.returncode})")
                    return p.returncode or 1
        return 130
    finally:
        if bar is not None:
            bar.close()
        w.close()
