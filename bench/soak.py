"""Soak: the planner and the sim in real time at a high rate for minutes; per minute the
planner's memory, CPU, achieved rate, missed ticks and latency, to show drift (or its absence).

    .venv/bin/python bench/soak.py --minutes 10 [--rate 500] [--task critical_maze]

Real processes on loopback DDS, an own ROS domain. Prints one row per minute and a verdict:
RSS growth after the first minute (target <= 5 %) and the latency p99 of the last minute
against the second (drift).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.context import Context
from rclpy.node import Node
from rclpy.task import Future

from tdavq_ros.nodes import ros_io
from tdavq_ros.nodes.domain import claim_domain
from tdavq_ros.training.run_config import resolve

BIN = Path(sys.executable).parent
TICK = os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--task", default="critical_maze")
    ap.add_argument("--executor", default="events", help="the nodes' executor (events|single)")
    ap.add_argument("--out", default=None, help="folder for the checkpoint (default: a temp one)")
    args = ap.parse_args()
    # SIGTERM, or SIGINT even when started in the background (which ignores it), stops the
    # soak as Ctrl-C does: the finally below stops the nodes it started
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)
    dom = claim_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    task = resolve(args.task)
    out = Path(args.out or f"/tmp/tdavq-soak-{os.getpid()}")
    out.mkdir(parents=True, exist_ok=True)
    common = ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
              f"executor:={args.executor}"]  # fmt: skip
    sim = subprocess.Popen(
        [str(BIN / "sim"), "--ros-args", *common, "-p", f"rate:={args.rate}"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    pl = subprocess.Popen(
        [str(BIN / "planner"), "--ros-args", *common, "-p", f"control_rate:={args.rate}",
         "-p", f"save_path:={out / 'soak.npz'}", "-p", "max_trials:=-1"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    ctx = Context()
    rclpy.init(
        context=ctx, domain_id=dom, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
    )
    node = Node("soak_probe", context=ctx)
    ex = ros_io.make_executor("events", ctx)
    ex.add_node(node)
    cmds = [0]
    diag: list[DiagnosticArray] = []
    node.create_subscription(
        TwistStamped, "cmd_vel", lambda m: cmds.__setitem__(0, cmds[0] + 1), ros_io.COMMAND_QOS
    )
    node.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 10)

    def values(name: str) -> dict[str, str]:
        for arr in reversed(diag[-5:]):
            for s in arr.status:
                if s.name.endswith(name):
                    return {kv.key: kv.value for kv in s.values}
        return {}

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            ex.spin_until_future_complete(Future(), timeout_sec=min(left, 0.25))

    print(
        f"soak: {args.task} at {args.rate:.0f} Hz for {args.minutes:g} min, {args.executor} "
        f"executor (planner pid {pl.pid})"
    )
    print(
        "| minute | RSS MB | CPU % | commands/s | missed ticks (due minus run) | latency p99 ms "
        "| trials | cells |"
    )
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    try:
        spin(5.0)  # start-up and discovery
        c0, t0, m0 = (
            cpu_s(pl.pid),
            time.monotonic(),
            int(values("control loop").get("missed_ticks", 0)),
        )
        n0, k0 = cmds[0], int(values("control loop").get("ticks", 0))
        for minute in range(1, int(args.minutes) + 1):
            spin(60.0)
            c1, t1, n1 = cpu_s(pl.pid), time.monotonic(), cmds[0]
            loop, learner = values("control loop"), values("learner")
            m1, k1 = int(loop.get("missed_ticks", 0)), int(loop.get("ticks", 0))
            due = (k1 - k0) + (m1 - m0)  # ticks run plus ticks missed
            row = (
                minute, rss_mb(pl.pid), 100 * (c1 - c0) / (t1 - t0), (n1 - n0) / (t1 - t0),
                f"{m1 - m0} of {due} ({100.0 * (m1 - m0) / max(due, 1):.2f} %)",
                float(loop.get("latency_p99_ms", "nan")), learner.get("trial", "?"),
                learner.get("cells", "?"),
            )  # fmt: skip
            rows.append(row)
            print(
                f"| {row[0]} | {row[1]:.1f} | {row[2]:.0f} | {row[3]:.0f} | {row[4]} | "
                f"{row[5]:.3f} | {row[6]} | {row[7]} |",
                flush=True,
            )
            c0, t0, n0, m0, k0 = c1, t1, n1, m1, k1
            if pl.poll() is not None:
                print(f"planner exited with {pl.returncode}")
                break
    except KeyboardInterrupt:
        print(f"interrupted after {len(rows)} minutes")
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        for p in (pl, sim):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in (pl, sim):
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    if len(rows) >= 3:
        growth = (rows[-1][1] - rows[0][1]) / rows[0][1] * 100
        print(
            f"RSS after minute 1: {rows[0][1]:.1f} MB, at the end {rows[-1][1]:.1f} MB "
            f"({growth:+.1f} %; target <= 5 %); latency p99 minute 2 {rows[1][5]:.3f} ms, last "
            f"{rows[-1][5]:.3f} ms"
        )


if __name__ == "__main__":
    main()
