"""The planner learning through a real base's motion, side by side with the ideal sim.

    python bench/bench_dynamics.py [--task open_maze] [--trials 600] [--seed 0] [--rows ...]

Each row runs the sim (lock-step, so every run is deterministic and as fast as messages go) and
the planner as real processes on loopback DDS, the sim either ideal or a realistic base: a
first-order velocity lag (in control periods), 1 % or 5 % pose noise (of a task step),
``max_speed`` at half the default speed, a command latency. A probe records the planner's
``~/trial`` and ``~/decision`` and the sim's ground truth (``~/truth``: contacts). Printed per
row: trials until success over 50 trials first reaches 90 %, success over the last 50, median
steps of the last 50 successful trials, cells, decisions per second (wall), bumps per 100
decisions, and false bumps: moves read as blocked while the sim touched no wall, per 100 moves
in free space.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray

from tdavq_ros.bags.layouts import DECISION_FIELDS, table_rows
from tdavq_ros.nodes import ros_io
from tdavq_ros.nodes.domain import claim_domain
from tdavq_ros.training import run_config
from tdavq_ros.training.trial_log import read_metrics

BIN = Path(sys.executable).parent
LABELS = {"decision": DECISION_FIELDS, "truth": "t,x,y,contact,moved"}
#: row name -> (sim parameters in control periods / fractions of a step, planner parameters)
ROWS = {
    "ideal": ({}, {}),
    "lag 0.3": ({"tau": 0.3}, {}),
    "lag 1.0": ({"tau": 1.0}, {}),
    "noise 1%": ({"tau": 0.3, "pose_noise": 0.01}, {}),
    "noise 5%": ({"tau": 0.3, "pose_noise": 0.05}, {}),
    "max_speed half": ({"tau": 0.3}, {"max_speed": 0.5}),
    "latency 1": ({"tau": 0.3, "latency": 1.0}, {}),
}


def sim_args(row: dict[str, float], rate: float, step_m: float) -> list[str]:
    """The sim's realistic parameters from a row given in periods and steps."""
    if not row:
        return []
    out = ["dynamics:=realistic"]
    for k, v in row.items():
        if k in ("tau", "latency"):
            out.append(f"{k}:={v / rate}")
        elif k == "pose_noise":
            out.append(f"{k}:={v * step_m}")
        else:
            out.append(f"{k}:={v}")
    return out


def planner_args(row: dict[str, float], rate: float, step_m: float) -> list[str]:
    return [f"max_speed:={v * step_m * rate}" if k == "max_speed" else f"{k}:={v}"
            for k, v in row.items()]  # fmt: skip


def run_row(task: str, trials: int, seed: int, sim_row: dict, pl_row: dict, rate: float,
            out: Path, domain: int, settle: float = 1.2) -> dict[str, float]:  # fmt: skip
    """One row's run; ``settle``: wall seconds between the probe hearing both streams and the
    planner's activation (at least 1.2: the sim counts its truth listeners once a second)."""
    cfg = run_config.load(task)
    step_m = cfg.task.step * cfg.task.unit
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    path = str(cfg.path)

    def start(exe: str, params: list[str], log: str) -> subprocess.Popen:
        args = [str(BIN / exe), "--ros-args", "--params-file", path, "-p", f"task_file:={path}"]
        for p in params:
            args += ["-p", p]
        return subprocess.Popen(
            args, env=env, stdout=open(out / log, "w"), stderr=subprocess.STDOUT
        )

    sim = start("sim", ["mode:=lockstep", f"rate:={rate}", f"seed:={seed}",
                        *sim_args(sim_row, rate, step_m)], "sim.log")  # fmt: skip
    ctx = Context()
    rclpy.init(
        context=ctx, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
    )
    node = Node("bench_dynamics", context=ctx)
    ex = ros_io.make_executor("events", ctx)
    ex.add_node(node)
    rows: dict[str, list] = {"decision": [], "truth": []}
    subs = [
        node.create_subscription(
            Float64MultiArray,
            topic,
            lambda m, n=name: rows[n].extend(table_rows(m, LABELS[n])),
            ros_io.LOCKSTEP_QOS,
        )
        for name, topic in (("decision", "/tdavq_planner/decision"), ("truth", "/tdavq_sim/truth"))
    ]
    pl = start("planner", ["use_sim_time:=true", f"control_rate:={rate}", f"seed:={seed}",
                           f"max_trials:={trials}", "exit_when_done:=true", "autostart:=false",
                           f"save_path:={out / 'ck.npz'}",
                           *planner_args(pl_row, rate, step_m)], "planner.log")  # fmt: skip
    try:
        # configure, wait until the probe hears the planner's and the sim's streams, then
        # activate: nothing of the run is missed while discovery completes
        ok = _transition(node, ex, pl, Transition.TRANSITION_CONFIGURE)
        end = time.monotonic() + 20
        while ok and not all(s.get_publisher_count() for s in subs) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(max(settle, 1.2))  # the sim counts its truth listeners once a second
        ok = ok and _transition(node, ex, pl, Transition.TRANSITION_ACTIVATE)
        if not ok:
            raise RuntimeError(f"the planner did not start: {(out / 'planner.log').read_text()}")
        t0 = time.monotonic()
        while pl.poll() is None:
            ex.spin_until_future_complete(Future(), timeout_sec=0.1)
        wall = time.monotonic() - t0
        ex.spin_until_future_complete(Future(), timeout_sec=1.0)  # the last batches
    finally:
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        for p in (pl, sim):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
    log = read_metrics(out / "ck.trials.csv")
    rows["trial"] = [[log["trial"][i], log["steps"][i], 0.0, log["success"][i], log["cells"][i]]
                     for i in range(len(log["trial"]))]  # fmt: skip
    return summarize(rows, wall)


def _transition(node: Node, ex: object, pl: subprocess.Popen, tid: int) -> bool:
    """A lifecycle transition of the planner; False if refused, unanswered, or it exited."""
    cli = node.create_client(ChangeState, "/tdavq_planner/change_state")
    end = time.monotonic() + 30
    while not cli.service_is_ready():
        if time.monotonic() > end or pl.poll() is not None:
            return False
        ex.spin_once(timeout_sec=0.05)
    # let the server match this client's reply reader too: Fast DDS waits only 100 ms for it
    # before it drops a reply (ros2/rmw_fastrtps#704)
    settle_end = time.monotonic() + 0.5
    while time.monotonic() < settle_end:
        ex.spin_once(timeout_sec=0.05)
    req = ChangeState.Request()
    req.transition.id = tid
    fut = cli.call_async(req)
    while not fut.done():
        if time.monotonic() > end or pl.poll() is not None:
            return False
        ex.spin_once(timeout_sec=0.05)
    return bool(fut.result() and fut.result().success)


def summarize(rows: dict[str, list], wall: float) -> dict[str, float]:
    tr = np.array(rows["trial"]) if rows["trial"] else np.zeros((0, 6))
    ok = tr[:, 3] if len(tr) else np.zeros(0)
    win = np.convolve(ok, np.ones(50), "valid") / 50 if len(ok) >= 50 else np.zeros(0)
    first90 = int(np.argmax(win >= 0.9)) + 50 if (win >= 0.9).any() else -1
    steps = tr[:, 1][ok > 0][-50:] if len(tr) else np.zeros(0)
    d = np.array(rows["decision"]) if rows["decision"] else np.zeros((0, 6))
    t = np.array(rows["truth"]) if rows["truth"] else np.zeros((0, 5))
    free = false = 0
    if len(d) and len(t):
        touched = np.concatenate([[0], np.cumsum(t[:, 3] > 0)])  # contacts up to each row
        lo = np.searchsorted(t[:, 0], d[:, 0], side="right")
        hi = np.searchsorted(t[:, 0], d[:, 1], side="right")
        contact = touched[hi] - touched[lo] > 0
        free = int((~contact).sum())
        false = int(((~contact) & (d[:, 3] != 0)).sum())
    return {
        "trials": len(tr),
        "first90": first90,
        "last50": float(ok[-50:].mean()) if len(ok) else float("nan"),
        "steps": float(np.median(steps)) if len(steps) else float("nan"),
        "cells": int(tr[-1, 4]) if len(tr) else 0,
        "decisions_s": len(d) / wall if wall > 0 else float("nan"),
        "bumps100": 100.0 * float(np.mean(d[:, 3] != 0)) if len(d) else float("nan"),
        "false100": 100.0 * false / free if free else float("nan"),
        "contacts100": 100.0 * float(np.mean(contact)) if len(d) and len(t) else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="open_maze")
    ap.add_argument("--trials", type=int, default=600)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=10.0, help="control rate = sim rate (Hz)")
    ap.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows")
    args = ap.parse_args()
    print(f"{args.task}, {args.trials} trials, seed {args.seed}, lock-step at {args.rate} Hz")
    print(f"{'row':<16} {'90% at':>7} {'last50':>7} {'steps':>6} {'cells':>6} {'dec/s':>7} "
          f"{'bumps/100':>9} {'contacts/100':>12} {'false/100 free':>14}")  # fmt: skip
    for name in args.rows.split(","):
        sim_row, pl_row = ROWS[name]
        with tempfile.TemporaryDirectory() as tmp:
            r = run_row(args.task, args.trials, args.seed, sim_row, pl_row, args.rate,
                        Path(tmp), claim_domain())  # fmt: skip
        print(f"{name:<16} {r['first90']:>7} {r['last50']:>7.2f} {r['steps']:>6.1f} "
              f"{r['cells']:>6} {r['decisions_s']:>7.0f} {r['bumps100']:>9.1f} "
              f"{r['contacts100']:>12.1f} {r['false100']:>14.2f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
