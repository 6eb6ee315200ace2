"""Sim to robot on a room of the user's own (issue 44): a map drawn here, trained headless, the
checkpoint deployed on "the robot" (the project's sim on the same map, free-running on /clock,
a differential base with lag, noise and wheel slip), real processes."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
import yaml
from rostest_util import new_domain, start

from tdavq_ros.training.maps import FREE, OCCUPIED, UNKNOWN, OccupancyMap, save_map
from tdavq_ros.training.trial_log import read_metrics

RES = 0.05


def office(path: Path) -> Path:
    """7 m x 5 m at 0.05 m a pixel, unknown outside a building of 6 m x 4 m: a corridor along
    its top (y 3 to 4.5 m), two rooms below it, each with a door two lattice steps (1 m) wide
    onto the corridor; 0.1 m walls."""
    d = np.full((round(5.0 / RES), round(7.0 / RES)), UNKNOWN, dtype=np.int8)

    def fill(x0, y0, x1, y1, v):
        d[round(y0 / RES) : round(y1 / RES), round(x0 / RES) : round(x1 / RES)] = v

    fill(0.5, 0.5, 6.5, 4.5, OCCUPIED)
    fill(0.6, 0.6, 6.4, 4.4, FREE)
    fill(0.5, 2.95, 6.5, 3.05, OCCUPIED)  # the corridor's wall
    fill(3.45, 0.5, 3.55, 3.0, OCCUPIED)  # between the rooms
    fill(1.5, 2.9, 2.5, 3.1, FREE)  # the left room's door
    fill(4.5, 2.9, 5.5, 3.1, FREE)  # the right room's door
    save_map(OccupancyMap(d, RES, (0.0, 0.0), "test_deploy"), path / "office")
    return path / "office.yaml"


def task_file(path: Path) -> Path:
    """The task over the map: start in the left room, the goal the right one."""
    sim = {"world": "map", "map": "office.yaml", "unit": 1.0, "step": 0.5,
           "robot_radius": 0.125, "goal": [3.6, 0.6, 6.4, 2.9], "start": [0.6, 0.6, 3.4, 2.9],
           "n_beams": 16, "beam_range": 3.5, "max_steps": 200}  # fmt: skip
    # fmt: off
    planner = {
        "task": {"kind": "maze", "unit": 1.0, "step": 0.5, "goal": list(sim["goal"]),
                 "map": "office.yaml", "workspace_margin": 0.5},
        "learner": {"chi": 0.4, "delta": 0.45, "alpha": 0.2, "gamma": 0.97, "lam": 0.8,
                    "epsilon_start": 1.0, "epsilon_end": 0.05, "epsilon_decay_trials": 3000},
        "run": {"trials": 5000, "max_steps": 200},
    }
    # fmt: on
    out = path / "office_task.yaml"
    out.write_text(yaml.safe_dump({"tdavq_sim": {"ros__parameters": sim},
                                   "tdavq_planner": {"ros__parameters": planner}}))  # fmt: skip
    return out


def test_a_policy_trained_headless_on_a_map_drives_a_realistic_base_on_it(tmp_path):
    """Headless on the map (the fast path), then the checkpoint on the sim's differential base
    (a 0.3-period lag, 1 % noise, 2 % wheel slip) free-running at 20x, the planner on sim time
    going on learning for 30 trials counted from the checkpoint (max_trials 30): it succeeds
    at least 0.9 times as often as the headless last 100 did, in at most 1.3 times their
    decisions per successful trial, and says when it is done."""
    from tdavq_ros.training import run_config
    from tdavq_ros.training.runner import train

    office(tmp_path)
    task = task_file(tmp_path)
    cfg = run_config.load(task)
    agent, res = train(cfg, seed=0, out=tmp_path / "headless", progress=False)
    last = res[-100:]
    head_ok = np.mean([r.success for r in last])
    head_steps = np.mean([r.steps for r in last if r.success])
    assert head_ok >= 0.95, head_ok  # learnt headless
    dom = new_domain()
    common = ["--params-file", str(task), "-p", f"task_file:={task}"]
    sim = start("sim", [*common, "-p", "mode:=freerun", "-p", "rtf:=20.0", "-p", "rate:=10.0",
                        "-p", "dynamics:=realistic", "-p", "base:=differential", "-p",
                        "tau:=0.03", "-p", "pose_noise:=0.005", "-p", "yaw_noise:=0.01",
                        "-p", "slip_noise:=0.02", "-p", "max_accel:=1.0", "-p",
                        "max_angular_accel:=3.2"], dom, tmp_path / "sim.log")  # fmt: skip
    pl = start("planner", [*common, "-p", "use_sim_time:=true", "-p", "control_rate:=10.0",
                           "-p", "drive:=differential", "-p", "speed:=0.5", "-p",
                           f"checkpoint:={tmp_path / 'headless' / 'checkpoint.npz'}", "-p",
                           "max_trials:=30", "-p", "exit_when_done:=true", "-p",
                           f"save_path:={tmp_path / 'robot.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        t0 = time.monotonic()
        pl.p.wait(400)
        wall = time.monotonic() - t0
    finally:
        code = pl.stop()
        sim.stop()
    out = pl.output()
    assert code == 0, out[-3000:]
    m = read_metrics(tmp_path / "robot.trials.csv")
    assert len(m["trial"]) == 30 and m["trial"][0] == agent.trial + 1, m["trial"]
    ok = np.asarray(m["success"], dtype=float)
    steps = np.asarray(m["steps"], dtype=float)
    robot_steps = steps[ok > 0].mean() if ok.any() else np.inf
    print(
        f"headless: {len(res)} trials, last 100 {head_ok:.2f} in {head_steps:.1f}; robot: "
        f"{ok.mean():.2f} in {robot_steps:.1f} decisions ({wall:.0f} s)"
    )
    assert ok.mean() >= 0.9 * head_ok, (ok.mean(), head_ok)
    assert robot_steps <= 1.3 * head_steps, (robot_steps, head_steps)
    assert "done after" in out and f"starting from {tmp_path / 'headless'}" in out
    with open(tmp_path / "robot.trials.csv") as f:
        assert all(r["end"] != "aborted" for r in csv.DictReader(f))
