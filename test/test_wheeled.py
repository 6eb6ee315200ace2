"""The planner on a base it did not model: PyBullet's Husky, a skid-steer URDF with wheel physics
(``wheeled_driver.py``), free-running on /clock as Gazebo runs, connected as a TurtleBot3 user
connects one (``/odom`` as nav_msgs/Odometry, ``/cmd_vel`` as plain Twist, a homing service):
differential commands only, and it learns the room. Then the sensors a mobile robot carries,
one test each (``wheeled_run.py``): odometry alone, where a bump must cost little; a 360-beam
laser at 5 Hz; AMCL's latched pose that comes only on motion, composed with odometry."""

from __future__ import annotations

import json
import signal
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from rostest_util import BIN, new_domain, ros_env, start
from wheeled_driver import DT, ROOM_TASK, STARTS, WALL
from wheeled_run import AMCL_PLANNER, LASER, SCAN, amcl, run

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


# -- a TurtleBot3-sized base in a room of 8 x 6 cells of 0.5 m (18 start cells, a mean shortest
# path of 6.7 moves), at 0.3 m/s; each run learns for 40 trials, epsilon 0.4 down to 0.05 over
# 25, and is judged on its last 10 (the benchmark's wheeled rows run the 80). The three
# set-ups run in one module fixture, free-running at 20x, two at a time (a driver and planner
# pair takes about 0.9 of a core there): AMCL's (the longest: its jumps slow the first trials)
# beside odometry's, then the laser's; each test judges its own run -----------------------

FAST = {"epsilon_decay_trials": 25}
RTF = 20.0
SETUPS = {
    "odom": {},
    "laser": {"driver": LASER, "planner": {**SCAN, "stop_distance": 0.3}},
    # latched once the planner has the odometry (it starts 3 s before the driver), a jump
    # every 40th fix
    "amcl": {"driver": amcl(40, 40), "planner_first": 3.0, "planner": AMCL_PLANNER},
}  # fmt: skip


@pytest.fixture(scope="module")
def tb3(tmp_path_factory):
    """The three set-ups' runs, two at a time (each on a domain of its own)."""
    base = tmp_path_factory.mktemp("tb3")

    def one(name: str):
        return name, run(base / name, new_domain(), trials=40, rtf=RTF, learner=FAST,
                         timeout=400, **SETUPS[name])  # fmt: skip

    with ThreadPoolExecutor(2) as pool:
        return dict(pool.map(one, ("amcl", "odom", "laser")))


def learnt(r, n: int = 10) -> None:
    """The last ``n`` trials reach the goal (all but one at least) in at most 1.5 times the
    shortest lattice path, summed over those that did."""
    last = r.last(n)
    assert len(r.steps) >= 40, r.log[-3000:]
    assert last["success"] >= 0.9 and last["path_ratio"] <= 1.5, (last, r.steps.tolist())


def longest_contact(r) -> float:
    """The longest wall contact (s of sim time)."""
    return max((c[-1] for c in r.stats["contact_log"]), default=0) * DT


def test_on_odometry_alone_a_bump_costs_little_and_the_room_is_learnt(tb3):
    """No laser: a bump is a contact, seen by the halt rule in about halt_time (0.5 s) once a
    base that got going stops, not by stall_time's window of 5 s: no contact lasts over 1.5 s,
    the base touches a wall in under 5 % of the time (the issue measured 20 % before), and
    learns."""
    r = tb3["odom"]
    assert r.code == 0, r.log[-3000:]
    learnt(r)
    assert r.stats["contacts"] > 0  # it did bump (no laser), so the next two mean something
    assert longest_contact(r) <= 1.5, r.stats["contact_log"]
    assert r.contact_share <= 0.05, (r.contact_share, r.stats)
    assert "halt_time 0.5 s" in r.log


def test_with_a_laser_the_room_is_learnt_and_walls_are_not_touched(tb3):
    """A 360-beam laser at 5 Hz with 1 cm of noise on /scan and stop_distance 0.3 m, more than
    the 0.25 m a lattice point beside a wall has: no cell is cut off (moves into those cells
    reach them), at most one wall contact per 100 decisions, and the learner does not collapse
    into a loop between two free cells (the issue's trials 30-39 ran to the step limit). No
    contact lasts over 1.5 s (a back-up after a skid-steer's turn drifted 9 cm pursued a point
    beside the base and reversed blind into a wall for 13 s)."""
    r = tb3["laser"]
    assert r.code == 0, r.log[-3000:]
    learnt(r)
    assert r.contacts_per_100 <= 1.0, (r.contacts_per_100, r.stats)
    assert longest_contact(r) <= 1.5, r.stats["contact_log"]
    assert r.stats["scans"] > 1000


def test_with_amcl_the_first_command_needs_no_motion_and_no_trial_ends_silent(tb3):
    """AMCL as nav2_amcl publishes: one latched pose once the planner has the odometry (40 s
    of sim time, 2 s or more of wall time, after the driver's start), then only after 0.25 m or
    0.2 rad of motion; odometry from its own origin, drifting with 2 % wheel slip, and a
    relocalisation jump of 0.3 m every 40th pose, each way (bench_dynamics' row jumps every
    15th: half the moves end relocalised and the first trials take 3-20x the shortest path).
    The planner composes the map pose from the two: the first command goes out within 2 s
    (wall) of the localiser's first pose, which no motion brought; no trial ends as silent
    (aborted); the jumps end moves without learning from them, and the room is learnt in the
    map frame."""
    r = tb3["amcl"]
    assert r.code == 0, r.log[-3000:]
    st = r.stats
    assert st["amcl_up"] is not None and st["first_move"] is not None, st
    assert st["first_move_wall"] - st["amcl_up_wall"] <= 2.0, st
    assert "aborted" not in set(r.metrics["end"]), r.metrics["end"]
    assert st["jumps"] >= 4 and "relocalised by 0.3" in r.log
    learnt(r)
