"""The ROS control loop: achieved rate, tick periods, latency, and lock-step training speed.

    python bench/bench_ros.py [--seconds S]

Real-time mode at 100, 500 and 1000 Hz: the sim publishes at the control rate, the planner runs
its timer; a probe records the stamps of cmd_vel (tick periods, achieved rate) and reads the
planner's diagnostics (missed ticks, observation-to-command latency). Lock-step: sim + planner
with sim time; steps per second from /clock. Real processes on loopback DDS, own domain.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from tdavq_ros.nodes import ros_io

BIN = Path(sys.executable).parent


def _env(dom: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _start(exe: str, args: list[str], dom: int) -> subprocess.Popen:
    return subprocess.Popen(
        [str(BIN / exe), "--ros-args", *args],
        env=_env(dom),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()


def _probe(dom: int):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=dom)
    node = Node("bench_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    return ctx, node, ex


def _spin(ex, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)


def realtime(rate: float, seconds: float, loop: str = "thread") -> dict[str, float]:
    dom = random.randint(120, 220)
    sim = _start("sim", ["-p", f"rate:={rate}", "-p", "cmd_timeout:=1.0"], dom)
    pl = _start("planner", ["-p", f"control_rate:={rate}", "-p", f"control_loop:={loop}"], dom)
    ctx, node, ex = _probe(dom)
    stamps: list[float] = []
    diag: list[DiagnosticArray] = []
    node.create_subscription(
        TwistStamped,
        "cmd_vel",
        lambda m: stamps.append(ros_io.stamp_to_s(m.header.stamp)),
        ros_io.COMMAND_QOS,
    )
    node.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 10)
    try:
        _spin(ex, 3.0)  # warm-up: discovery, first trials
        n0 = len(stamps)
        missed0 = _missed(diag)
        _spin(ex, seconds)
        got = np.array(stamps[n0:])
        _spin(ex, 1.2)
        per = np.diff(got) * 1e3
        vals = _values(diag)
        return {
            "rate": len(got) / seconds,
            "p50": float(np.percentile(per, 50)),
            "p99": float(np.percentile(per, 99)),
            "missed": _missed(diag) - missed0,
            "ticks": len(got),
            "lat50": float(vals.get("latency_p50_ms", "nan")),
            "lat99": float(vals.get("latency_p99_ms", "nan")),
        }
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        _stop(pl, sim)


def _values(diag: list[DiagnosticArray]) -> dict[str, str]:
    for arr in reversed(diag):
        for s in arr.status:
            if s.name.endswith("control loop"):
                return {kv.key: kv.value for kv in s.values}
    return {}


def _missed(diag: list[DiagnosticArray]) -> int:
    return int(_values(diag).get("missed_ticks", 0))


def lockstep(seconds: float) -> float:
    """Steps per second, counted as the planner's commands (one per world step)."""
    dom = random.randint(120, 220)
    sim = _start("sim", ["-p", "mode:=lockstep"], dom)
    pl = _start("planner", ["-p", "use_sim_time:=true"], dom)
    ctx, node, ex = _probe(dom)
    ticks: list[float] = []
    node.create_subscription(
        TwistStamped, "cmd_vel", lambda m: ticks.append(time.monotonic()), ros_io.LOCKSTEP_QOS
    )
    try:
        _spin(ex, 3.0)
        n0 = len(ticks)
        _spin(ex, seconds)
        return (len(ticks) - n0) / seconds
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        _stop(pl, sim)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--loops", default="timer,thread", help="control_loop values, side by side")
    ap.add_argument("--rates", default="100,500,1000", help="control rates (Hz)")
    ap.add_argument("--no-lockstep", action="store_true")
    args = ap.parse_args()
    print(
        f"{'loop':<7} {'mode':<18} {'achieved Hz':>11} {'period p50':>10} {'p99 (ms)':>9} "
        f"{'missed':>11} {'latency p50':>11} {'p99 (ms)':>9}"
    )
    for rate in (float(r) for r in args.rates.split(",")):
        for loop in args.loops.split(","):
            r = realtime(rate, args.seconds, loop)
            print(
                f"{loop:<7} {f'real-time {rate:.0f} Hz':<18} {r['rate']:>11.1f} "
                f"{r['p50']:>10.3f} {r['p99']:>9.3f} {r['missed']:>5}/{r['ticks']:<5} "
                f"{r['lat50']:>11.3f} {r['lat99']:>9.3f}",
                flush=True,
            )
    if args.no_lockstep:
        return
    print(f"lock-step training: {lockstep(args.seconds):.0f} steps/s")
    print("targets: 1 kHz with <= 0.1 % missed ticks; lock-step >= 1500 steps/s")


if __name__ == "__main__":
    main()
