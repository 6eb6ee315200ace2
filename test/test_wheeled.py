"""The planner on a base it did not model: PyBullet's Husky, a skid-steer URDF with wheel physics
(``wheeled_driver.py``), free-running on /clock at 20 times real time as Gazebo runs,
connected as a TurtleBot3 user connects one (``/odom`` as nav_msgs/Odometry, ``/cmd_vel`` as
plain Twist, a homing service): differential commands only, and it learns the room."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import numpy as np
from rostest_util import BIN, new_domain, ros_env, start
from wheeled_driver import ROOM_TASK, STARTS, WALL

from tdavq_ros.training.trial_log import read_metrics

HERE = Path(__file__).resolve().parent
TRIALS = 30


def shortest(start: tuple[float, float]) -> int:
    """Moves from a start cell to the goal column (x >= 3), around the wall across x = 2 from
    y = 1 up: east along the bottom row, so down first from above it."""
    x, y = start
    assert WALL == (2.0, 1.0, 2.15, 3.0) and x == 0.5
    return int(y - 0.5) + 3


def test_a_skid_steer_husky_learns_a_small_room_with_differential_commands_only(tmp_path):
    dom = new_domain()
    task = tmp_path / "room.yaml"
    task.write_text(ROOM_TASK)
    stats = tmp_path / "stats.json"
    log = open(tmp_path / "driver.log", "w")
    drv = subprocess.Popen(
        [str(BIN / "python"), str(HERE / "wheeled_driver.py"), "--rtf", "20", "--stats",
         str(stats)], env=ros_env(dom), stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                           f"save_path:={tmp_path / 'ck.npz'}", "-p", f"max_trials:={TRIALS}",
                           "-p", "exit_when_done:=true", "-r", "cmd_vel:=/cmd_vel", "-r",
                           "pose:=/odom"], dom, tmp_path / "planner.log")  # fmt: skip
    try:
        pl.p.wait(240)
    finally:
        code = pl.stop()
        drv.send_signal(signal.SIGINT)
        drv.wait(20)
        log.close()
    assert code == 0, pl.output()
    out = pl.output()
    assert "differential drive, commands at 10.0 Hz of sim time" in out
    got = json.loads(stats.read_text())
    # what the base was told: forward speed and turn rate only, never a sideways velocity
    assert got["commands"] > 1000 and got["with_linear_y"] == 0
    assert got["with_angular_z"] > 0.5 * got["commands"]
    assert got["sim_s"] > 5 * got["wall_s"]  # it ran free, far faster than real time
    m = read_metrics(tmp_path / "ck.trials.csv")
    steps, success = np.array(m["steps"], dtype=float), np.array(m["success"], dtype=float)
    assert len(steps) == TRIALS
    # learnt: at epsilon 0.05 the last 10 trials (all but one at least) reach the goal, their
    # median within 1.5x the room's mean shortest path (4 moves); an untrained one wanders
    # (ties: at random) or hits max_steps (25). The median, not the mean: one exploratory
    # detour of a skid-steer base can cost 10 moves or more (a suite run's last 10: 5 5 5 3 11
    # 6 18 3 5 5, a mean of 6.6 and a median of 5), and the free-running clock makes each run
    # differ.
    mean_path = np.mean([shortest(s) for s in STARTS])
    assert success[-10:].mean() >= 0.9, m
    assert np.median(steps[-10:][success[-10:] > 0]) <= 1.5 * mean_path, m
