"""`tdavq demo` end to end with real processes: sim, recorder and planner on their own domain.

What the demo claims is checked against records it did not compute itself: the bag (read with
rosbags) against the planner's trial log and checkpoint; the processes it started by scanning
/proc for anything left on the test's ROS_DOMAIN_ID."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from rostest_util import BIN, new_domain, ros_env

from tdavq_ros.core import load
from tdavq_ros.training.trial_log import read_metrics


def _on_domain(domain: int) -> list[tuple[int, str]]:
    """Processes of this user that run with ROS_DOMAIN_ID=domain (pid, command line)."""
    found = []
    key = f"ROS_DOMAIN_ID={domain}".encode()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            if key in (d / "environ").read_bytes().split(b"\0"):
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
                found.append((int(d.name), cmd))
        except OSError:  # gone, or not ours
            continue
    return found


def _trial_rows(bag: Path) -> list[list[float]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    rows = []
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic == "/tdavq_planner/trial"]
        for conn, _, raw in r.messages(connections=conns):
            rows.append([float(v) for v in ts.deserialize_cdr(raw, conn.msgtype).data])
    return rows


def _demo(args: list[str], domain: int, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [str(BIN / "tdavq"), "demo", *args],
        env=ros_env(domain),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_for_trials(out, n: int, timeout: float = 120.0):
    """The planner's trial log under ``out`` once it holds more than ``n`` lines (or at the
    timeout); asserts the planner finished a trial at all."""
    end = time.monotonic() + timeout
    log = out / "checkpoint.trials.csv"
    while time.monotonic() < end and not (log.exists() and log.read_text().count("\n") > n):
        time.sleep(0.1)
    assert log.exists(), "the planner never finished a trial"
    return log


def _wait_gone(domain: int, timeout: float = 15.0) -> list[tuple[int, str]]:
    end = time.monotonic() + timeout
    while (left := _on_domain(domain)) and time.monotonic() < end:
        time.sleep(0.2)
    return left


def test_demo_runs_records_and_analyses_what_it_was_asked(tmp_path):
    dom, out = new_domain(), tmp_path / "d"
    p = _demo(["--task", "open_maze", "--trials", "6", "--out", str(out)], dom)
    so, se = p.communicate(timeout=180)
    assert p.returncode == 0, so + se
    assert _wait_gone(dom) == []
    agent = load(out / "checkpoint.npz")
    assert agent.trial == 6 and not agent.in_trial
    log = read_metrics(out / "checkpoint.trials.csv")
    np.testing.assert_array_equal(log["trial"], np.arange(1, 7))
    # the bag, read independently, holds the same six trials the planner logged
    rows = _trial_rows(out / "bag")
    assert [int(r[0]) for r in rows] == list(range(1, 7))
    assert [int(r[1]) for r in rows] == log["steps"].astype(int).tolist()
    assert [int(r[4]) for r in rows] == log["cells"].astype(int).tolist()
    assert int(log["cells"][-1]) == agent.n_cells
    summary = (out / "analysis" / "summary.md").read_text()
    assert "- trials: 6 (trial 1 to 6)" in summary
    assert "trials: 6 (trial 1 to 6)" in so  # the summary is printed too
    for fig in ("partition.png", "success.png", "learning.png"):
        assert (out / "analysis" / fig).stat().st_size > 1000


def test_the_demo_runs_on_a_map_of_ones_own_the_office_example(tmp_path):
    """``tdavq demo --task office``: the sim's walls and the planner's workspace from the
    example's map_server map (config/maps/office.yaml), lock-step, three trials, each in the
    trial log and in the bag, the learnt states inside the map, the bag analysed."""
    dom, out = new_domain(), tmp_path / "d"
    p = _demo(["--task", "office", "--trials", "3", "--out", str(out)], dom)
    so, se = p.communicate(timeout=180)
    assert p.returncode == 0, so + se
    log = read_metrics(out / "checkpoint.trials.csv")
    np.testing.assert_array_equal(log["trial"], [1, 2, 3])
    assert [int(r[1]) for r in _trial_rows(out / "bag")] == log["steps"].astype(int).tolist()
    assert "map (" in (out / "sim.log").read_text()  # the sim's world is the map
    cw = load(out / "checkpoint.npz").codewords  # states in map metres, inside its 20 x 15 m
    assert len(cw) and (cw >= 0.0).all() and (cw[:, 0] <= 20.0).all() and (cw[:, 1] <= 15.0).all()
    assert (out / "analysis" / "partition.png").stat().st_size > 1000


def test_demo_refuses_an_out_folder_holding_an_earlier_run(tmp_path):
    dom, out = new_domain(), tmp_path / "d"
    (out / "bag").mkdir(parents=True)
    t = time.monotonic()
    p = _demo(["--trials", "3", "--out", str(out)], dom)
    so, se = p.communicate(timeout=60)
    assert p.returncode == 2, so + se
    assert "holds an earlier demo" in se and str(out / "bag") in se
    assert "Traceback" not in se
    assert not (out / "checkpoint.npz").exists() and list(out.iterdir()) == [out / "bag"]
    assert time.monotonic() - t < 30  # refused before any node started (no logs written)


def test_sim_killed_mid_run_stops_the_demo_and_keeps_the_learning(tmp_path):
    """SIGKILL the simulator: the demo says which process died, stops the others (nothing is
    left on the domain), and the planner's checkpoint keeps every trial it finished."""
    dom, out = new_domain(), tmp_path / "d"
    p = _demo(["--task", "open_maze", "--trials", "2000", "--out", str(out)], dom)
    try:
        log = _wait_for_trials(out, 4)
        sims = [pid for pid, cmd in _on_domain(dom) if "sim_bridge.sim_node" in cmd]
        assert len(sims) == 1
        os.kill(sims[0], signal.SIGKILL)
        so, se = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode not in (0, 130), so + se
    assert "the sim process stopped (exit -9)" in se
    assert _wait_gone(dom) == []
    agent = load(out / "checkpoint.npz")
    done = read_metrics(log)
    assert agent.trial >= 4 and not agent.in_trial
    np.testing.assert_array_equal(done["trial"], np.arange(1, agent.trial + 1))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_demo_stops_every_node_within_2_s_and_names_the_analysis(tmp_path, sig):
    """Ctrl-C (or SIGTERM) mid-run: the demo and all its nodes are gone within 2 s, nothing
    prints a traceback, and instead of analysing the partial bag it says how to."""
    dom, out = new_domain(), tmp_path / "d"
    p = _demo(["--task", "open_maze", "--trials", "5000", "--out", str(out)], dom)
    try:
        _wait_for_trials(out, 3)
        nodes = _on_domain(dom)
        assert len(nodes) >= 4  # the demo, sim, recorder, planner
        t0 = time.monotonic()
        p.send_signal(sig)
        so, se = p.communicate(timeout=30)
        stopped = time.monotonic() - t0
        left = _wait_gone(dom, timeout=0.0)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, so + se
    assert stopped <= 2.0 and left == [], (stopped, left)
    assert f"tdavq analyze {out / 'bag'}" in so and "figures" not in so, so
    logs = "".join((out / f"{k}.log").read_text() for k in ("sim", "recorder", "planner"))
    assert "Traceback" not in se + so + logs, se + logs
    assert not (out / "analysis").exists()
