"""The planner on a robot-like base, not only its ideal sim: the sim's realistic mode (velocity
lag, pose noise, a speed limit), lock-step so each run is deterministic and load-independent,
real processes on loopback DDS. The sim's ground truth (``~/truth``: where it touched a wall)
checks what the planner read as bumps. The runs are ``bench/bench_dynamics.py``'s."""

from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from rostest_util import new_domain

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from bench_dynamics import ROWS, run_row

ROOM = """
# a small room with a wall half-way: starts on the left, the goal on the right
tdavq_sim:
  ros__parameters:
    world: open_maze
    unit: 0.5
    size: [8.0, 5.0]
    walls: [4.0, 0.0, 5.0, 3.0]
    goal: [7.0, 0.0, 8.0, 5.0]
    start: [0.0, 0.0, 2.0, 5.0]
    step: 1.0
    max_steps: 80
tdavq_planner:
  ros__parameters:
    task: {kind: maze, unit: 0.5, step: 1.0, goal: [7.0, 0.0, 8.0, 5.0],
           workspace: [0.0, 0.0, 8.0, 5.0]}
    learner: {chi: 0.4, delta: 1.5, alpha: 0.2, gamma: 0.95, lam: 0.8, epsilon_start: 1.0,
              epsilon_end: 0.05, epsilon_decay_trials: 100}
    run: {trials: 150, max_steps: 80}
"""
TRIALS = 150


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every row of the comparison, once for the module: (summary, rows)."""
    d = tmp_path_factory.mktemp("motion")
    task = d / "room.yaml"
    task.write_text(ROOM)

    def one(name: str) -> tuple[str, dict]:
        sim_row, pl_row = ROWS[name]
        (d / name).mkdir()
        return name, run_row(str(task), TRIALS, 0, sim_row, pl_row, 10.0, d / name, new_domain())

    names = ("ideal", "lag 0.3", "lag 1.0", "noise 1%", "max_speed half")
    with ThreadPoolExecutor(2) as pool:  # two runs at a time: each is two processes on DDS
        return dict(pool.map(one, names))


@pytest.mark.parametrize("row", ["lag 0.3", "lag 1.0", "noise 1%", "max_speed half"])
def test_a_lagging_noisy_or_slow_base_learns_as_well_as_the_ideal_sim(runs, row):
    """Within the same trials: the ideal sim's last-50 success, successful trials at most
    1.25x as long (in decisions), at most 1.5x the cells. A base that lags or reads a noisy
    pose ends its moves a little apart and so splits more: 1.1-1.4x the ideal's cells over
    seeds 0-2 (9-10 cells against 11-14), while its successful trials were shorter (6-8
    decisions against 8.5-9.5)."""
    ideal, r = runs["ideal"], runs[row]
    assert ideal["trials"] == r["trials"] == TRIALS
    assert ideal["last50"] >= 0.9  # the room is learnt: the comparison means something
    assert r["last50"] >= ideal["last50"] - 0.02, (row, r, ideal)
    assert r["steps"] <= 1.25 * ideal["steps"], (row, r, ideal)
    assert r["cells"] <= 1.5 * ideal["cells"], (row, r, ideal)


@pytest.mark.parametrize("row", ["ideal", "lag 0.3", "lag 1.0", "noise 1%", "max_speed half"])
def test_moves_in_free_space_are_not_read_as_bumps_and_walls_are(runs, row):
    """Against the sim's ground truth: at most 2 % of the moves that touched no wall ended as
    blocked; and bumps happen (the room's walls are found)."""
    r = runs[row]
    assert r["false100"] <= 2.0, (row, r)
    assert r["bumps100"] > 2.0, (row, r)  # not a detector that never fires


def test_a_noisy_lock_step_run_does_not_depend_on_wall_clock_time(tmp_path):
    """Two runs of the noisy base side by side, one activated 2 s later (its sim publishes its
    first period again meanwhile), writing no checkpoint between trials (its trials never wait
    for the disk) and with its sim publishing the held first period again only every 0.8 s
    (so the planner's 0.5 s watchdog runs before the first period is heard after activation,
    whose stop once answered that period): the same trial log, row for row. Lock-step leaves
    nothing to the machine's load."""
    task = tmp_path / "room.yaml"
    task.write_text(ROOM)
    sim_row, _ = ROWS["noise 1%"]

    def one(variant: tuple[str, dict, dict, float]) -> list[str]:
        name, sim_extra, pl_row, settle = variant
        out = tmp_path / name
        out.mkdir()
        run_row(str(task), 40, 0, {**sim_row, **sim_extra}, pl_row, 10.0, out, new_domain(),
                settle)  # fmt: skip
        return (out / "ck.trials.csv").read_text().splitlines()

    variants = [
        ("now", {}, {"save_every": 1}, 1.2),
        ("later", {"idle_republish": 0.8}, {"save_every": 0}, 3.2),
    ]
    with ThreadPoolExecutor(2) as pool:
        a, b = pool.map(one, variants)
    assert len(a) == len(b) == 41
    assert a == b


def test_a_free_running_sim_at_five_times_real_time_gets_commands_at_the_rate_of_sim_time(
    tmp_path,
):
    """The sim in freerun mode (a differential base, /clock at 5x, never waiting) and the
    planner with use_sim_time and no lockstep, as beside Gazebo: commands come at control_rate
    of simulated time (within 5 %), carry no linear.y, and moves end in decisions."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rosgraph_msgs.msg import Clock
    from rostest_util import probe_node, spin_for, spin_until, start
    from std_msgs.msg import Float64MultiArray

    from tdavq_ros.bags.layouts import decision_rows
    from tdavq_ros.nodes import ros_io

    dom = new_domain()
    task = tmp_path / "room.yaml"
    task.write_text(ROOM)
    common = ["--params-file", str(task), "-p", f"task_file:={task}"]
    sim = start("sim", [*common, "-p", "mode:=freerun", "-p", "rtf:=5.0", "-p", "rate:=10.0",
                        "-p", "dynamics:=realistic", "-p", "base:=differential"], dom,
                tmp_path / "sim.log")  # fmt: skip
    pl = start("planner", [*common, "-p", "use_sim_time:=true", "-p", "drive:=differential",
                           "-p", "speed:=0.5", "-p", "control_rate:=10.0", "-p",
                           f"save_path:={tmp_path / 'ck.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            cmds, clock, moves = [], [], []
            node.create_subscription(
                TwistStamped, "cmd_vel",
                lambda m: cmds.append((ros_io.stamp_to_s(m.header.stamp), m.twist.linear.y)),
                ros_io.COMMAND_QOS,
            )  # fmt: skip
            node.create_subscription(
                Clock, "/clock", lambda m: clock.append(ros_io.stamp_to_s(m.clock)), 10
            )
            node.create_subscription(Float64MultiArray, "/tdavq_planner/decision",
                                     lambda m: moves.extend(decision_rows(m)),
                                     ros_io.LOCKSTEP_QOS)  # fmt: skip
            assert spin_until(ex, lambda: len(cmds) >= 20 and clock, 60), pl.output()
            t_wall, t_sim = rclpy.clock.Clock().now().nanoseconds * 1e-9, clock[-1]
            spin_for(ex, 6.0)
            wall = rclpy.clock.Clock().now().nanoseconds * 1e-9 - t_wall
            sim_span = clock[-1] - t_sim
            window = [c for c in cmds if t_sim <= c[0] <= clock[-1]]
    finally:
        pl.stop()
        sim.stop()
    assert sim_span > 3.0 * wall, (sim_span, wall)  # it ran free, near 5x
    rate = len(window) / sim_span
    assert abs(rate - 10.0) <= 0.5, (rate, len(window), sim_span)
    assert all(y == 0.0 for _, y in cmds)
    assert len(moves) >= 5
    assert "commands at 10.0 Hz of sim time" in pl.output()


@pytest.mark.parametrize("mode, rtf", [("realtime", 1.0), ("freerun", 5.0), ("freerun", 0.2)])
def test_a_realistic_base_stops_within_cmd_timeout_of_a_silent_planner(tmp_path, mode, rtf):
    """The sim with a realistic base, in real time and free-running on /clock at 5x and 0.2x:
    commands east at 0.2 m/s until its ground truth shows it moving (ten periods: an event,
    not a time, so a busy machine does not cut it short), then none. It goes on while the last
    command is fresh and stands still from cmd_timeout (0.5 s plus twice the probe's lag: 1 s
    at 5x; of sim time when it runs free)
    and two periods after it on (a base that kept its last velocity would go on 0.01 m a
    period)."""
    from geometry_msgs.msg import TwistStamped
    from rosgraph_msgs.msg import Clock
    from rostest_util import probe_node, spin_until, start
    from std_msgs.msg import Float64MultiArray

    from sim_bridge.sim_node import TRUTH_FIELDS
    from tdavq_ros.bags.layouts import table_rows
    from tdavq_ros.nodes import ros_io

    dom = new_domain()
    task = tmp_path / "room.yaml"
    task.write_text(ROOM)
    free = mode == "freerun"
    # the probe's view of the sim's time lags the sim by its own latency (about 50 ms of wall
    # time at most here: up to 0.25 s of sim time at 5x): the last command acted a little
    # after ``last``, so the bounds carry that lag, and cmd_timeout leaves a window of ten
    # periods or more past it (at 5x, 0.5 s left 0.05 s: one row of the truth, or none)
    lag = 0.05 * rtf if free else 0.05
    rate, timeout = 20.0, 0.5 + 2 * lag
    sim = start("sim", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                        "dynamics:=realistic", "-p", "tau:=0.01", "-p", f"rate:={rate}", "-p",
                        f"mode:={mode}", "-p", f"rtf:={rtf}", "-p", f"cmd_timeout:={timeout}"],
                dom, tmp_path / "sim.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            truth, clock = [], [0.0]
            node.create_subscription(Float64MultiArray, "/tdavq_sim/truth",
                                     lambda m: truth.extend(table_rows(m, TRUTH_FIELDS)),
                                     ros_io.LOCKSTEP_QOS)  # fmt: skip
            node.create_subscription(Clock, "/clock",
                                     lambda m: clock.__setitem__(0, ros_io.stamp_to_s(m.clock)),
                                     10)  # fmt: skip
            pub = node.create_publisher(TwistStamped, "cmd_vel", ros_io.COMMAND_QOS)
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 20)
            # the sim counts its truth listener once a second: wait for its rows to flow
            assert spin_until(ex, lambda: len(truth) > 5, 20)
            msg = TwistStamped()
            msg.twist.linear.x = 0.2
            n0 = len(truth)

            def moving() -> int:
                return sum(r[4] > 1e-4 for r in truth[n0:])

            def command() -> bool:
                msg.header.stamp = node.get_clock().now().to_msg()
                pub.publish(msg)
                return moving() >= 10

            # commands at about the sim's rate until ten periods of motion are seen
            assert spin_until(ex, command, 60), "the base never moved"
            last = clock[0] if free else time.time()  # the sim time of the last command
            span = timeout + 2 / rate + 20 / rate  # the stop, then 20 periods of standing
            assert spin_until(ex, lambda: truth and truth[-1][0] > last + span, 60 / rtf)
    finally:
        sim.stop()
    rows = np.array(truth)
    # within the bounds the base keeps going while its command is fresh (a timeout counted in
    # wall time would stop it after a fifth of cmd_timeout of sim time at 0.2x) and stands
    # still after (at 5x a wall-clock timeout would be 5 s of sim time)
    still = rows[(rows[:, 0] > last + lag + 2 / rate) & (rows[:, 0] < last + timeout - 2 / rate)]
    assert len(still) and still[:, 4].min() > 1e-3, still[:, 4].min() if len(still) else still
    after = rows[rows[:, 0] > last + lag + timeout + 3 / rate]  # and the lag's decay
    assert len(after) >= 15 and after[:, 4].max() < 1e-4, after[:, 4].max()


def test_on_a_slow_free_running_clock_timeouts_and_ticks_count_in_sim_time(tmp_path):
    """The sim free-running at 0.5x (a pose every 0.1 s of sim time: 0.2 s of wall time) and
    the planner with input_timeout 0.15 s: in sim time no input is ever silent, and the ticks
    missed are at most what the clock itself skipped; counted on the wall clock every pose
    would be late and half the ticks missed. (A sim whose own timer runs late on a busy
    machine steps twice at once, and a timer on sim time cannot tick for a period the clock
    jumped over: a suite run on a loaded machine saw 17 % missed, counted correctly. That the
    count is exact is test_online_status's loop on a fake free-running clock.)"""
    from diagnostic_msgs.msg import DiagnosticArray
    from rostest_util import probe_node, spin_until, start

    dom = new_domain()
    task = tmp_path / "room.yaml"
    task.write_text(ROOM)
    common = ["--params-file", str(task), "-p", f"task_file:={task}"]
    sim = start("sim", [*common, "-p", "mode:=freerun", "-p", "rtf:=0.5", "-p", "rate:=10.0"],
                dom, tmp_path / "sim.log")  # fmt: skip
    pl = start("planner", [*common, "-p", "use_sim_time:=true", "-p", "control_rate:=10.0",
                           "-p", "input_timeout:=0.15", "-p",
                           f"save_path:={tmp_path / 'ck.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            diags = []
            node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)

            def loop(arr):
                for st in arr.status:
                    if st.name.endswith("control loop"):
                        return {kv.key: kv.value for kv in st.values}
                return None

            def settled():
                vals = [loop(a) for a in diags]
                return sum(v is not None and int(v["ticks"]) > 10 for v in vals) >= 3

            assert spin_until(ex, settled, 60), pl.output()
    finally:
        pl.stop()
        sim.stop()
    last = loop(diags[-1])
    assert float(last["missed_share"]) < 0.25, last  # wall-clock counting: 0.5
    assert float(last["achieved_rate"]) > 0.75 * 10.0, last  # in sim time (wall: 5 Hz)
    assert "input silent" not in pl.output()
