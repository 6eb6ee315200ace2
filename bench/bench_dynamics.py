"""The planner learning through a real base's motion, side by side with the ideal sim.

    python bench/bench_dynamics.py [--task open_maze] [--trials 600] [--seed 0] [--rows ...]
                                   [--against ideal] [--jobs 2] [--set ROW:KEY=VALUE ...]

Each row runs the sim and the planner as real processes on loopback DDS, the sim either ideal
or a realistic base: holonomic (a first-order velocity lag in control periods, 1 % or 5 % pose
noise of a task step, ``max_speed`` at half the default speed, a command latency) or
differential (a unicycle that takes ``linear.x`` and ``angular.z`` only: lag on both, angular
acceleration limits, wheel slip, yaw noise; the planner with ``drive: differential`` at a
robot's speed; with a scanner on `range`, the ``scan`` rows). Rows run in lock-step
(deterministic, as fast as messages go, whatever else the machine does) unless they run free
(``mode: freerun`` at a real-time factor, the planner on sim time as beside Gazebo: run those
on a quiet machine). ``--jobs`` runs rows side by side after the reference.

Every row starts its trials at the same cells: the sim draws them on a stream of their own,
and the sim's ``~/starts`` are compared with the reference row's (``--against``). Printed per
row: trials until success over 50 trials first reaches 90 %; success over the last 50; decisions
per successful trial over the last 50 and, paired, the ratio to the reference over the trials
of the last 50 both succeeded in (same starts); cells; sim and wall seconds per decision; bumps
per 100 decisions; false bumps (moves read as blocked while the sim touched no wall) per 100
moves in free space; the share of control periods in wall contact (ground truth) and its ratio
to the reference's; the share of sim time spent turning in place; commands per second of sim
time against ``control_rate``.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray

from sim_bridge.sim_node import START_FIELDS, TRUTH_FIELDS
from tdavq_ros.bags.layouts import DECISION_FIELDS, table_rows
from tdavq_ros.nodes import ros_io
from tdavq_ros.nodes.domain import claim_domain
from tdavq_ros.training import run_config
from tdavq_ros.training.trial_log import read_metrics

BIN = Path(sys.executable).parent
LABELS = {"decision": DECISION_FIELDS, "truth": TRUTH_FIELDS}
#: a differential base as a robot has it (TurtleBot3-like, scaled to the maze's 0.5 m step):
#: 0.5 m/s, turns at Nav2's 1.8 rad/s, ramps at 1 m/s^2 and 3.2 rad/s^2
DIFF_SIM = {"base": "differential", "max_accel": 1.0, "max_angular_accel": 3.2}
DIFF_PLANNER = {"drive": "differential", "speed": 0.5}
#: a scanner on `range` (the sim's 16 beams): stop 0.28 m before a wall, the robot 0.125 m
#: in radius (the maze's 0.25 units)
SCAN = {"stop_distance": 0.28, "robot_radius": 0.125}
#: lag 0.3 period, 1 % of a step of pose noise and 0.01 rad of yaw noise
DIFF_NOISY = {**DIFF_SIM, "tau": 0.3, "pose_noise": 0.01, "yaw_noise": 0.01}
#: row name -> (sim parameters: tau, latency in control periods, pose_noise in steps, the rest
#: as they are; planner parameters: max_speed_steps = max_speed in steps per period, the rest
#: as they are)
ROWS = {
    "ideal": ({}, {}),
    "lag 0.3": ({"tau": 0.3}, {}),
    "lag 1.0": ({"tau": 1.0}, {}),
    "noise 1%": ({"tau": 0.3, "pose_noise": 0.01}, {}),
    "noise 5%": ({"tau": 0.3, "pose_noise": 0.05}, {}),
    "max_speed half": ({"tau": 0.3}, {"max_speed_steps": 0.5}),
    "lag noise half": ({"tau": 0.3, "pose_noise": 0.01}, {"max_speed_steps": 0.5}),
    "latency 1": ({"tau": 0.3, "latency": 1.0}, {}),
    "scan": ({"tau": 0.3, "pose_noise": 0.01, "max_accel": 1.0}, {**SCAN, "speed": 0.5}),
    "scan approach": (  # and slowing down over the last half step of each move
        {"tau": 0.3, "pose_noise": 0.01, "max_accel": 1.0},
        {**SCAN, "speed": 0.5, "approach_velocity_scaling_dist": 0.25},
    ),
    "lag noise half step": (  # the moves before lattice moves: one step from where they begin
        {"tau": 0.3, "pose_noise": 0.01},
        {"max_speed_steps": 0.5, "move_target": "step"},
    ),
    "diff ideal": (DIFF_SIM, DIFF_PLANNER),
    "diff lag 0.3": ({**DIFF_SIM, "tau": 0.3}, DIFF_PLANNER),
    "diff noise 1%": (DIFF_NOISY, DIFF_PLANNER),
    "diff noise 1% step": (DIFF_NOISY, {**DIFF_PLANNER, "move_target": "step"}),
    "diff slip 2%": ({**DIFF_NOISY, "slip_noise": 0.02}, DIFF_PLANNER),
    "diff max_speed half": ({**DIFF_SIM, "tau": 0.3}, {**DIFF_PLANNER, "max_speed": 0.25}),
    "diff scan": (DIFF_NOISY, {**DIFF_PLANNER, **SCAN}),
    "diff scan approach": (  # and slowing down over the last half step of each move
        DIFF_NOISY,
        {**DIFF_PLANNER, **SCAN, "approach_velocity_scaling_dist": 0.25},
    ),
    "diff freerun x5": ({**DIFF_NOISY, "mode": "freerun", "rtf": 5.0}, DIFF_PLANNER),
}
for _rtf in (0.5, 1.0, 5.0, 10.0):  # a holonomic base on a free-running /clock
    ROWS[f"freerun x{_rtf:g}"] = ({"tau": 0.3, "pose_noise": 0.01, "mode": "freerun",
                                   "rtf": _rtf}, {})  # fmt: skip
ROWS = {k: (dict(a), dict(b)) for k, (a, b) in ROWS.items()}
#: rows against the wheeled driver (``test/wheeled_driver.py``: PyBullet's Husky with wheel
#: physics at a TurtleBot3's footprint, free-running on /clock, its own starts, which every row
#: of a seed shares) in its 8 x 6-cell room: (driver arguments, planner parameters). Run them
#: with ``--rows tb3...`` and ``--trials 80``; ratios against the first row named.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
from wheeled_run import AMCL_PLANNER as TB3_AMCL  # noqa: E402 (the test folder's module)
from wheeled_run import LASER, amcl  # noqa: E402
from wheeled_run import SCAN as TB3_SCAN  # noqa: E402

AMCL = amcl(20, 15)  # latched 20 s of sim time after the driver's start, a jump every 15th fix
WHEELED = {
    "tb3 odom": ((), {}),
    "tb3 laser": (LASER, TB3_SCAN),
    "tb3 amcl": (AMCL, TB3_AMCL),
    **{f"tb3 laser stop {d:g}": (LASER, {**TB3_SCAN, "stop_distance": d})
       for d in (0.175, 0.3, 0.4)},
    "tb3 odom halt off": ((), {"halt_time": 0.0}),
    "tb3 laser pose state": (LASER, {**TB3_SCAN, "lattice_state": False}),
}  # fmt: skip
ROWS.update({k: ({}, {}) for k in WHEELED})  # (named in --rows; run by run_wheeled)


def sim_args(row: dict, rate: float, step_m: float) -> list[str]:
    """The sim's parameters from a row given in periods and steps."""
    out = [f"mode:={row.get('mode', 'lockstep')}"]
    real = {k: v for k, v in row.items() if k != "mode"}
    if real.keys() - {"rtf"}:
        out.append("dynamics:=realistic")
    for k, v in real.items():
        if k in ("tau", "latency"):
            out.append(f"{k}:={v / rate}")
        elif k == "pose_noise":
            out.append(f"{k}:={v * step_m}")
        else:
            out.append(f"{k}:={v}")
    return out


def planner_args(row: dict, rate: float, step_m: float) -> list[str]:
    return [f"max_speed:={v * step_m * rate}" if k == "max_speed_steps" else f"{k}:={v}"
            for k, v in row.items()]  # fmt: skip


def run_row(task: str, trials: int, seed: int, sim_row: dict, pl_row: dict, rate: float,
            out: Path, domain: int, settle: float = 1.2) -> dict:  # fmt: skip
    """One row's run; ``settle``: wall seconds between the probe hearing both streams and the
    planner's activation (at least 1.2: the sim counts its truth listeners once a second)."""
    cfg = run_config.load(task)
    step_m = cfg.task.step * cfg.task.unit
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    path = str(cfg.path)
    lockstep = sim_row.get("mode", "lockstep") == "lockstep"

    def start(exe: str, params: list[str], log: str) -> subprocess.Popen:
        args = [str(BIN / exe), "--ros-args", "--params-file", path, "-p", f"task_file:={path}"]
        for p in params:
            args += ["-p", p]
        return subprocess.Popen(
            args, env=env, stdout=open(out / log, "w"), stderr=subprocess.STDOUT
        )

    sim = start("sim", [f"rate:={rate}", f"seed:={seed}", *sim_args(sim_row, rate, step_m)],
                "sim.log")  # fmt: skip
    ctx = Context()
    rclpy.init(
        context=ctx, domain_id=domain, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO
    )
    node = Node("bench_dynamics", context=ctx)
    ex = ros_io.make_executor("events", ctx)
    ex.add_node(node)
    rows: dict[str, list] = {"decision": [], "truth": [], "starts": [], "cmd": []}
    subs = [
        node.create_subscription(
            Float64MultiArray,
            topic,
            lambda m, n=name: rows[n].extend(table_rows(m, LABELS[n])),
            ros_io.LOCKSTEP_QOS,
        )
        for name, topic in (("decision", "/tdavq_planner/decision"), ("truth", "/tdavq_sim/truth"))
    ]
    node.create_subscription(
        Float64MultiArray, "/tdavq_sim/starts",
        lambda m: rows["starts"].append(list(m.data)) if m.layout.dim and
        m.layout.dim[0].label == START_FIELDS else None, ros_io.HISTORY_QOS,
    )  # fmt: skip
    node.create_subscription(
        TwistStamped, "/cmd_vel", lambda m: rows["cmd"].append(ros_io.stamp_to_s(m.header.stamp)),
        ros_io.LOCKSTEP_QOS,
    )  # fmt: skip
    clock = ["lockstep:=true"] if lockstep else []
    pl = start("planner", ["use_sim_time:=true", *clock, f"control_rate:={rate}", f"seed:={seed}",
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
            if sim.poll() is not None:
                raise RuntimeError(f"the sim exited: {(out / 'sim.log').read_text()[-2000:]}")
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
    return summarize(rows, wall, rate)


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


def summarize(rows: dict[str, list], wall: float, rate: float = 10.0) -> dict:
    """A row's figures (and its per-trial steps, successes and starts, for pairing)."""
    tr = np.array(rows["trial"]) if rows["trial"] else np.zeros((0, 6))
    ok = tr[:, 3] if len(tr) else np.zeros(0)
    win = np.convolve(ok, np.ones(50), "valid") / 50 if len(ok) >= 50 else np.zeros(0)
    first90 = int(np.argmax(win >= 0.9)) + 50 if (win >= 0.9).any() else -1
    last = tr[-50:] if len(tr) else np.zeros((0, 6))
    won = last[last[:, 3] > 0] if len(last) else last
    d = np.array(rows["decision"]) if rows["decision"] else np.zeros((0, 7))
    t = np.array(rows["truth"]) if rows["truth"] else np.zeros((0, 6))
    free = false = 0
    contact = np.zeros(0, dtype=bool)
    if len(d) and len(t):
        touched = np.concatenate([[0], np.cumsum(t[:, 3] > 0)])  # contacts up to each row
        lo = np.searchsorted(t[:, 0], d[:, 0], side="right")
        hi = np.searchsorted(t[:, 0], d[:, 1], side="right")
        contact = touched[hi] - touched[lo] > 0
        free = int((~contact).sum())
        # a stall read in free space (an obstacle stop is before contact by design: apart)
        false = int(((~contact) & (d[:, 3] != 0) & (d[:, 3] != 4)).sum())
    sim_span = float(d[-1, 1] - d[0, 0]) if len(d) else float("nan")
    cmd = np.array(rows.get("cmd", []))
    cmd = cmd[(cmd >= d[0, 0]) & (cmd <= d[-1, 1])] if len(d) and len(cmd) else cmd
    return {
        "trials": len(tr),
        "first90": first90,
        "last50": float(ok[-50:].mean()) if len(ok) else float("nan"),
        "steps": float(np.median(won[:, 1])) if len(won) else float("nan"),
        "mean_steps": float(won[:, 1].mean()) if len(won) else float("nan"),
        "cells": int(tr[-1, 4]) if len(tr) else 0,
        "decisions_s": len(d) / wall if wall > 0 else float("nan"),
        "sim_per_decision": sim_span / len(d) if len(d) else float("nan"),
        "wall_per_decision": wall / len(d) if len(d) else float("nan"),
        "bumps100": 100.0 * float(np.mean(d[:, 3] != 0)) if len(d) else float("nan"),
        "obstacles100": 100.0 * float(np.mean(d[:, 3] == 4)) if len(d) else float("nan"),
        "false100": 100.0 * false / free if free else float("nan"),
        "contacts100": 100.0 * float(np.mean(contact)) if len(contact) else float("nan"),
        "contact_share": float(np.mean(t[:, 3] > 0)) if len(t) else float("nan"),
        "turning": float(d[:, 6].sum()) / sim_span if len(d) and sim_span > 0 else 0.0,
        "cmd_rate": len(cmd) / sim_span / rate if len(cmd) and sim_span > 0 else float("nan"),
        "per_trial": tr[:, [1, 3]].copy() if len(tr) else np.zeros((0, 2)),
        "starts": np.array(rows["starts"])[:, 1:3] if rows["starts"] else np.zeros((0, 2)),
    }


def paired(r: dict, ref: dict, last: int = 50) -> dict:
    """``r`` against ``ref`` over the same starts: whether the starts agree trial by trial,
    and the ratio of decisions summed over the trials of the last ``last`` both succeeded in."""
    n = min(len(r["per_trial"]), len(ref["per_trial"]))
    k = min(n, len(r["starts"]), len(ref["starts"]))
    same = bool(k) and bool(np.allclose(r["starts"][:k], ref["starts"][:k], atol=1e-6))
    a, b = r["per_trial"][:n][-last:], ref["per_trial"][:n][-last:]
    both = (a[:, 1] > 0) & (b[:, 1] > 0)
    ratio = float(a[both, 0].sum() / b[both, 0].sum()) if both.any() else float("nan")
    share = r["contact_share"] / ref["contact_share"] if ref["contact_share"] else float("nan")
    return {"starts_same": same, "starts_compared": k, "decisions_ratio": ratio,
            "paired_trials": int(both.sum()), "contact_ratio": share}  # fmt: skip


HEADER = (f"{'row':<20} {'90% at':>6} {'last50':>6} {'dec/ok':>6} {'ratio':>5} {'cells':>5} "
          f"{'sim s/dec':>9} {'wall ms/dec':>11} {'bumps':>5} {'false':>5} {'contact':>7} "
          f"{'c.ratio':>7} {'c/100':>5} {'turning':>7} {'cmd/rate':>8} starts")  # fmt: skip


def line(name: str, r: dict, p: dict) -> str:
    starts = f"same ({p['starts_compared']})" if p["starts_same"] else "DIFFER"
    return (f"{name:<20} {r['first90']:>6} {r['last50']:>6.2f} {r['mean_steps']:>6.1f} "
            f"{p['decisions_ratio']:>5.2f} {r['cells']:>5} {r['sim_per_decision']:>9.2f} "
            f"{1e3 * r['wall_per_decision']:>11.1f} {r['bumps100']:>5.1f} {r['false100']:>5.2f} "
            f"{100 * r['contact_share']:>6.1f}% {p['contact_ratio']:>7.2f} "
            f"{r['contacts100']:>5.1f} "
            f"{100 * r['turning']:>6.1f}% {r['cmd_rate']:>8.3f} {starts}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="open_maze")
    ap.add_argument("--trials", type=int, default=600)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=10.0, help="control rate = sim rate (Hz)")
    ap.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows")
    ap.add_argument("--against", default="ideal", help="the reference row (run first)")
    ap.add_argument("--rtf", type=float, default=4.0, help="the wheeled rows' real-time factor")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="ROW:KEY=VALUE",
        help="change one row's sim (sim.KEY) or planner (KEY) parameter",
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="rows run at once after the reference (free-running rows load the "
        "machine little; lock-step rows' wall times then count each other's)",
    )
    args = ap.parse_args()
    for item in args.set:
        name, _, kv = item.partition(":")
        key, _, value = kv.partition("=")
        sim_row, pl_row = ROWS[name]
        target = sim_row if key.startswith("sim.") else pl_row  # (each row has its own dicts)
        target[key.removeprefix("sim.")] = float(value) if _number(value) else value
    names = args.rows.split(",")
    wheeled = all(n in WHEELED for n in names)
    if wheeled and args.against == "ideal":  # the default: the wheeled rows have no ideal
        args.against = names[0]
    if args.against not in names:
        names.insert(0, args.against)
    names.sort(key=lambda n: n != args.against)
    where = (f"the wheeled driver's 8 x 6 room at {args.rtf:g}x" if wheeled
             else f"{args.task}, at {args.rate} Hz")  # fmt: skip
    print(f"{where}, {args.trials} trials, seed {args.seed}; ratios against "
          f"'{args.against}' over the same starts")  # fmt: skip
    print(HEADER)

    def one(name: str) -> dict:
        sim_row, pl_row = ROWS[name]
        if name in WHEELED:
            return run_wheeled(name, args.trials, args.seed, args.rtf)
        with tempfile.TemporaryDirectory() as tmp:
            return run_row(args.task, args.trials, args.seed, sim_row, pl_row, args.rate,
                           Path(tmp), claim_domain())  # fmt: skip

    ref = one(names[0])
    print(line(names[0], ref, paired(ref, ref)), flush=True)
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        futures = {pool.submit(one, n): n for n in names[1:]}
        for f in as_completed(futures):
            print(line(futures[f], f.result(), paired(f.result(), ref)), flush=True)


def run_wheeled(name: str, trials: int, seed: int, rtf: float) -> dict:
    """A wheeled row (``WHEELED``): its summary as ``summarize`` has it where the driver
    says (contacts begun per 100 decisions as ``contacts100``; the share of physics steps
    in contact), and the issue's figures: the last 30 trials' success and decisions over the
    shortest lattice path."""
    from wheeled_run import run

    driver, planner = WHEELED[name]
    with tempfile.TemporaryDirectory() as tmp:
        r = run(Path(tmp), claim_domain(), trials=trials, seed=seed, rtf=rtf, driver=driver,
                planner={**planner, **ROWS[name][1]})  # fmt: skip
    m, st = r.metrics, r.stats
    n = len(r.steps)
    ok = r.success
    win = np.convolve(ok, np.ones(50), "valid") / 50 if n >= 50 else np.zeros(0)
    last = r.last(30)
    print(f"  {name}: last 30 success {last['success']:.2f}, decisions / shortest path "
          f"{last['path_ratio']:.2f}, contact share {r.contact_share:.3f}, contacts per 100 "
          f"decisions {r.contacts_per_100:.2f}, sim {st.get('sim_s', 0):.0f} s in "
          f"{r.wall:.0f} s wall", flush=True)  # fmt: skip
    return {
        "trials": n,
        "first90": int(np.argmax(win >= 0.9)) + 50 if (win >= 0.9).any() else -1,
        "last50": float(ok[-50:].mean()) if n else float("nan"),
        "steps": float(np.median(r.steps[-50:][ok[-50:] > 0])) if ok[-50:].any() else np.nan,
        "mean_steps": float(r.steps[-50:][ok[-50:] > 0].mean()) if ok[-50:].any() else np.nan,
        "cells": int(m["cells"][-1]) if n else 0,
        "decisions_s": float(r.steps.sum()) / r.wall,
        "sim_per_decision": st.get("sim_s", np.nan) / max(r.steps.sum(), 1),
        "wall_per_decision": r.wall / max(r.steps.sum(), 1),
        "bumps100": float("nan"),
        "obstacles100": float("nan"),
        "false100": float("nan"),
        "contacts100": r.contacts_per_100,
        "contact_share": r.contact_share,
        "turning": 0.0,
        "cmd_rate": float("nan"),
        "per_trial": np.stack([r.steps, ok], axis=1) if n else np.zeros((0, 2)),
        "starts": np.array(st.get("starts", []))[:n, :2] if n else np.zeros((0, 2)),
    }


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


if __name__ == "__main__":
    main()
