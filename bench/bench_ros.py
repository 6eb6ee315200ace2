"""The ROS loop at robot rates, with both executors side by side in one run.

    python bench/bench_ros.py [--seconds S] [--rates 100,500,1000] [--executors events,single]

- real time: the sim steps at the control rate, the planner's timer ticks at it; a probe
  records cmd_vel's stamps (achieved rate, tick period) and reads the planner's diagnostics
  (missed ticks, observation-to-command latency);
- lock-step: sim + planner with sim time; steps per second from the planner's own tick count
  (its /diagnostics), nothing else on the loop;
- flood: bursts of 10 poses every 9 ms (best-effort sensor QoS, depth 5) at the planner and, on
  the same topic, a plain rclpy subscriber with the same QoS: what each received.

Beside each figure, in the same invocation, its ceiling (``bare_nodes.py``: plain rclpy, same
executor, message types and QoS): a bare timer node publishing TwistStamped at the same rate,
heard by the same probe (real time), and a bare two-process ping-pong (lock-step: one round
trip per step), also with ``/clock`` beside each ping and the pong side on sim time, as
lock-step sends the pose and ``/clock`` each period. Missed ticks are counted the planner's
way, ticks due by the elapsed time minus ticks run: inside from the planner's /diagnostics,
outside from the stamps the probe heard (due over the first to the last stamp, minus those
heard), the same for the bare timer.

Real processes on loopback DDS, each measurement on its own domain. Figures printed, never
asserted; medians of the tick periods, p99 from the planner's own 2000-sample window.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.context import Context
from rclpy.node import Node

from tdavq_ros.nodes import ros_io
from tdavq_ros.nodes.domain import claim_domain

BIN = Path(sys.executable).parent


def _env(dom: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _start(exe: str, args: list[str], dom: int) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / exe), "--ros-args", *args], env=_env(dom),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip


def _stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()


class Probe:
    """A node of this process on a domain, spun on the events executor."""

    def __init__(self, dom: int) -> None:
        self.ctx = Context()
        rclpy.init(
            context=self.ctx,
            domain_id=dom,
            signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
        )
        self.node = Node("bench_probe", context=self.ctx)
        self.ex = ros_io.make_executor("events", self.ctx)
        self.ex.add_node(self.node)

    def spin(self, seconds: float) -> None:
        """Serve every callback for ``seconds`` (spin_once would take one event per call)."""
        from rclpy.task import Future

        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.ex.spin_until_future_complete(Future(), timeout_sec=min(left, 0.25))

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _warm_up(probe: Probe, heard: list, ready: Callable[[], bool], limit: float = 60.0) -> None:
    """Spin until commands have been heard for a second on end and ``ready()`` (the planner's
    diagnostics counting ticks): a fixed 3 s warm-up let a slow start-up (the planner and
    the sim importing and configuring on two cores took 3-4 s in some runs) into the
    measured window, which then read as a slow loop (0.8 of the rate)."""
    end = time.monotonic() + limit
    while time.monotonic() < end:
        n = len(heard)
        probe.spin(1.0)
        if n and len(heard) > n and ready():
            return
    raise RuntimeError(f"no commands within {limit:.0f} s: the nodes did not start")


def _loop_values(diag: list[DiagnosticArray]) -> dict[str, str]:
    for arr in reversed(diag):
        for s in arr.status:
            if s.name.endswith("control loop"):
                return {kv.key: kv.value for kv in s.values}
    return {}


def _bare(args: list[str], dom: int, **kw: object) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(Path(__file__).with_name("bare_nodes.py")),
                             *args], env=_env(dom), **kw)  # fmt: skip


def missed_outside(stamps: np.ndarray, rate: float) -> tuple[int, int]:
    """(missed, due) from the stamps a subscriber heard: periods due from the first stamp to
    the last, minus the messages heard."""
    if len(stamps) < 2:
        return 0, len(stamps)
    due = int(np.rint((stamps[-1] - stamps[0]) * rate)) + 1
    return max(due - len(stamps), 0), due


def realtime(rate: float, seconds: float, executor: str, bare: bool = False) -> dict[str, float]:
    """The planner beside the sim at ``rate``; ``bare``: the bare timer node in their place."""
    dom = claim_domain()
    ex = f"executor:={executor}"
    if bare:
        procs = [_bare(["timer", str(rate), str(seconds + 10.0), executor], dom)]
    else:
        procs = [
            _start("sim", ["-p", f"rate:={rate}", "-p", "cmd_timeout:=1.0", "-p", ex], dom),
            _start("planner", ["-p", f"control_rate:={rate}", "-p", ex, "-p", "max_trials:=-1",
                               "-p", "save_path:=/tmp/bench_ros.npz"], dom),
        ]  # fmt: skip
    probe = Probe(dom)
    stamps: list[float] = []
    diag: list[DiagnosticArray] = []
    probe.node.create_subscription(TwistStamped, "cmd_vel",
                                   lambda m: stamps.append(ros_io.stamp_to_s(m.header.stamp)),
                                   ros_io.COMMAND_QOS)  # fmt: skip
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 10)
    try:
        _warm_up(probe, stamps, lambda: bare or _loop_values(diag).get("ticks", "0") != "0")
        n0, missed0 = len(stamps), int(_loop_values(diag).get("missed_ticks", 0))
        ticks0 = int(_loop_values(diag).get("ticks", 0))
        probe.spin(seconds)
        got = np.array(stamps[n0:])
        probe.spin(1.2)
        per = np.diff(got) * 1e3
        vals = _loop_values(diag)
        ticks = int(vals.get("ticks", 0)) - ticks0
        out_missed, out_due = missed_outside(got, rate)
        return {
            "rate": len(got) / seconds,
            "out_missed": out_missed,
            "out_due": out_due,
            "p50": float(np.percentile(per, 50)) if len(per) else float("nan"),
            "p99": float(np.percentile(per, 99)) if len(per) else float("nan"),
            "missed": int(vals.get("missed_ticks", 0)) - missed0,
            "ticks": ticks,
            "lat50": float(vals.get("latency_p50_ms", "nan")),
            "lat99": float(vals.get("latency_p99_ms", "nan")),
        }
    finally:
        probe.close()
        _stop(*reversed(procs))


def pingpong(seconds: float, executor: str, clock: bool = False) -> float:
    """Round trips per second of the bare ping-pong; ``clock``: with /clock beside the ping
    and the pong side on sim time."""
    dom = claim_domain()
    more = ["clock"] if clock else []
    pong = _bare(["pong", str(seconds + 30.0), executor, *more], dom)
    ping = _bare(["ping", str(seconds), executor, *more], dom, stdout=subprocess.PIPE,
                 text=True)  # fmt: skip
    try:
        return float(ping.communicate(timeout=seconds + 40.0)[0].strip() or "nan")
    finally:
        _stop(ping, pong)


def lockstep(seconds: float, executor: str) -> float:
    """Steps per second: the planner's ticks (one per world step) as its 1 Hz /diagnostics
    count them, over the diagnostics that arrived in the window. Nothing else listens to the
    loop, as nothing does in the ping-pong: a probe on cmd_vel made a third reader of every
    command (one more DDS delivery a step in the planner, a Python callback in the probe)."""
    dom = claim_domain()
    ex = f"executor:={executor}"
    sim = _start("sim", ["-p", "mode:=lockstep", "-p", ex], dom)
    pl = _start("planner", ["-p", "use_sim_time:=true", "-p", "lockstep:=true", "-p", ex, "-p",
                            "max_trials:=-1", "-p", "save_path:=/tmp/bench_ros.npz"],
                dom)  # fmt: skip
    probe = Probe(dom)
    seen: list[tuple[float, int]] = []  # (arrival, ticks) of each /diagnostics

    def on_diag(m: DiagnosticArray) -> None:
        ticks = _loop_values([m]).get("ticks")
        if ticks is not None:
            seen.append((time.monotonic(), int(ticks)))

    probe.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    try:
        end = time.monotonic() + 60.0
        while not (len(seen) >= 2 and seen[-2][1] > 0):  # ticking for a whole second
            if time.monotonic() > end:
                raise RuntimeError("no lock-step ticks within 60 s: the nodes did not start")
            probe.spin(0.1)
        k0 = len(seen) - 1
        probe.spin(seconds)
        while len(seen) == k0 + 1:
            probe.spin(0.05)
        (t0, n0), (t1, n1) = seen[k0], seen[-1]
        return (n1 - n0) / (t1 - t0)
    finally:
        probe.close()
        _stop(pl, sim)


FLOODER = """
import sys, time, rclpy
sys.path.insert(0, %r)
from geometry_msgs.msg import PoseStamped
from tdavq_ros.nodes import ros_io
rclpy.init()
n = rclpy.create_node("flooder")
pub = n.create_publisher(PoseStamped, "pose", ros_io.SENSOR_QOS)
time.sleep(3.0)
sent, end = 0, time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    for _ in range(10):
        m = PoseStamped()
        m.header.stamp = n.get_clock().now().to_msg()
        m.header.frame_id = "map"
        m.pose.position.x, m.pose.position.y = 1.25, 1.25
        pub.publish(m)
        sent += 1
    time.sleep(0.009)
print(sent, flush=True)
"""


def flood(seconds: float, executor: str) -> dict[str, float]:
    """Bursts of 10 poses every 9 ms: what the planner and a plain subscriber beside it got."""
    dom = claim_domain()
    pl = _start("planner", ["-p", f"executor:={executor}", "-p", "control_rate:=100.0",
                            "-p", "save_path:=/tmp/bench_ros.npz"], dom)  # fmt: skip
    probe = Probe(dom)
    plain: list[int] = []
    diag: list[DiagnosticArray] = []
    probe.node.create_subscription(PoseStamped, "pose", lambda m: plain.append(1),
                                   ros_io.SENSOR_QOS)  # fmt: skip
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 10)
    root = str(Path(__file__).resolve().parents[1])
    fl = subprocess.Popen([sys.executable, "-c", FLOODER % root, str(seconds)], env=_env(dom),
                          stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        probe.spin(seconds + 5.5)
        sent = int(fl.communicate(timeout=30)[0].strip() or 0)
        got = 0
        for arr in reversed(diag):
            for s in arr.status:
                if s.name.endswith("inputs"):
                    got = int({kv.key: kv.value for kv in s.values}.get("received_pose", 0))
            if got:
                break
        return {"sent": sent, "planner": got, "plain": len(plain)}
    finally:
        probe.close()
        _stop(pl, fl)


def _pct(missed: int, due: int) -> str:
    return f"{missed}/{due} ({100.0 * missed / due:.2f}%)" if due else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--executors", default="events,single", help="side by side, in this order")
    ap.add_argument("--rates", default="100,500,1000", help="control rates (Hz)")
    ap.add_argument("--no-lockstep", action="store_true")
    ap.add_argument("--no-flood", action="store_true")
    args = ap.parse_args()
    executors = args.executors.split(",")
    print(f"{'executor':<9} {'mode':<22} {'achieved Hz':>11} {'of bare':>7} {'period p50':>10} "
          f"{'p99 (ms)':>9} {'missed (diagnostics)':>21} {'missed (heard)':>19} "
          f"{'latency p50':>11} {'p99 (ms)':>9}")  # fmt: skip
    for rate in (float(r) for r in args.rates.split(",")):
        for ex in executors:
            b = realtime(rate, args.seconds, ex, bare=True)
            r = realtime(rate, args.seconds, ex)
            for name, x in ((f"bare timer {rate:.0f} Hz", b), (f"real-time {rate:.0f} Hz", r)):
                ratio = x["rate"] / b["rate"] if b["rate"] else float("nan")
                inside = "-" if x is b else _pct(x["missed"], x["ticks"])
                lat = "" if x is b else f"{x['lat50']:>11.3f} {x['lat99']:>9.3f}"
                print(f"{ex:<9} {name:<22} {x['rate']:>11.1f} {ratio:>7.3f} {x['p50']:>10.3f} "
                      f"{x['p99']:>9.3f} {inside:>21} "
                      f"{_pct(x['out_missed'], x['out_due']):>19} {lat}", flush=True)  # fmt: skip
    if not args.no_lockstep:
        for ex in executors:
            pp = pingpong(args.seconds, ex)
            ppc = pingpong(args.seconds, ex, clock=True)
            steps = lockstep(args.seconds, ex)
            print(f"{ex:<9} lock-step training: {steps:.0f} steps/s; bare ping-pong {pp:.0f} "
                  f"round trips/s ({steps / pp:.2f} of it), with /clock and sim time {ppc:.0f} "
                  f"({steps / ppc:.2f} of it)", flush=True)  # fmt: skip
    if not args.no_flood:
        for ex in executors:
            f = flood(args.seconds, ex)
            ratio = f["planner"] / f["plain"] if f["plain"] else float("nan")
            print(f"{ex:<9} flood: sent {f['sent']}, plain subscriber {f['plain']}, planner "
                  f"{f['planner']} ({ratio:.2f} of the plain one)", flush=True)  # fmt: skip
    print("targets (events): 1 kHz >= 0.98 of the bare timer with <= 0.5 % missed and latency "
          "p99 <= 1 ms; 500 Hz <= 0.1 % missed; lock-step >= 0.85 of the ping-pong; the flood "
          ">= 0.95 of the plain subscriber")  # fmt: skip


if __name__ == "__main__":
    main()
