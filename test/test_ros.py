"""The ROS nodes as real processes on loopback DDS, each test on its own ROS_DOMAIN_ID."""

from __future__ import annotations

import itertools
import math
import re
import time

import numpy as np
import pytest
import rostest_util
from diagnostic_msgs.msg import DiagnosticArray
from rostest_util import matched, new_domain, probe_node, spin_for, spin_until, start
from standin import StandInDriver, box_task
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from tdavq_ros.core import load
from tdavq_ros.nodes import ros_io
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import train
from tdavq_ros.training.trial_log import read_metrics


def _diag_value(arr: DiagnosticArray, status: str, key: str) -> str | None:
    for s in arr.status:
        if s.name.endswith(status):
            for kv in s.values:
                if kv.key == key:
                    return kv.value
    return None


@pytest.fixture
def box_file(tmp_path):
    def make(rate=50.0):
        return box_task(tmp_path / "box.yaml", rate=rate)

    return make


def test_stand_in_driver_rate_merge_and_trials(tmp_path, box_file):
    """The planner drives a driver written here (no PyBullet): commands at the configured rate,
    trials end and reset through the driver's service; ~/merge during a trial answers at once
    and merges at the trial's end (the trial log's merged cells equal the logged counts)."""
    dom = new_domain()
    task = box_file(rate=50.0)
    planner = start(
        "planner",
        ["-p", f"task_file:={task}", "--params-file", str(task), "-p",
         f"save_path:={tmp_path / 'run.npz'}"],
        dom,
        tmp_path / "planner.log",
    )  # fmt: skip
    try:
        with probe_node(dom, "driver") as (node, ex):
            trials: list[list[float]] = []
            node.create_subscription(
                Float64MultiArray,
                "/tdavq_planner/trial",
                lambda m: trials.append(list(m.data)),
                ros_io.LOCKSTEP_QOS,
            )
            assert matched(node, ex, "/tdavq_planner/trial"), planner.output()
            drv = StandInDriver(node)
            assert spin_until(ex, lambda: len(drv.cmds) > 300, 30), planner.output()
            stamps = np.array([c[0] for c in drv.cmds[-250:]])
            rate = 1.0 / np.median(np.diff(stamps))
            assert rate == pytest.approx(50.0, rel=0.05)
            speeds = [math.hypot(vx, vy) for _, vx, vy in drv.cmds[-250:]]
            moving = [s for s in speeds if s > 0]
            # one unit (0.5 m) per control period (0.02 s) = 25 m/s, or zero between trials
            assert moving and all(s == pytest.approx(25.0) for s in moving)
            assert spin_until(ex, lambda: len(trials) >= 3 and drv.resets >= 3, 30)
            assert trials[0][0] == 1 and trials[0][1] <= 60 and len(trials[0]) == 6
            r = rostest_util.call(node, ex, Trigger, "/tdavq_planner/merge", Trigger.Request())
            msg = r.message
            assert r.success and msg.startswith("merge at the end of trial "), msg
            k = int(msg.split("trial ")[1].split(" ")[0])
            assert spin_until(ex, lambda: len(trials) >= k, 30)
            assert spin_until(ex, lambda: "~/merge: cells before" in planner.output(), 10)
    finally:
        planner.stop()
    line = next(ln for ln in planner.output().splitlines() if "~/merge: cells before" in ln)
    before, after = (int(x) for x in re.findall(r"before (\d+), after (\d+)", line)[0])
    rows = read_metrics(tmp_path / "run.trials.csv")
    assert int(rows["merged"][k - 1]) == before - after and int(rows["cells"][k - 1]) == after


def test_stale_input_stops_within_a_period_nan_dropped_and_counted(tmp_path, box_file):
    dom = new_domain()
    task = box_file(rate=20.0)
    planner = start(
        "planner",
        ["-p", f"task_file:={task}", "--params-file", str(task)],
        dom,
        tmp_path / "planner.log",
    )
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node, nan_every=5)
            diags: list[DiagnosticArray] = []
            node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
            assert spin_until(ex, lambda: any(math.hypot(c[1], c[2]) > 0 for c in drv.cmds), 30)
            assert spin_until(
                ex,
                lambda: diags and int(_diag_value(diags[-1], "inputs", "rejected_nan") or 0) > 3,
                10,
            )
            # the driver falls silent: within input_timeout + one period the planner says zero
            drv.timer.cancel()
            t_silent = time.monotonic()
            spin_for(ex, 0.3 + 0.05 + 0.1)
            n0 = len(drv.cmds)
            spin_for(ex, 0.5)
            late = drv.cmds[n0:]
            assert late and all(c[1] == 0.0 and c[2] == 0.0 for c in late)
            assert spin_until(
                ex, lambda: "pose" in (_diag_value(diags[-1], "inputs", "silent") or ""), 5
            )
            assert time.monotonic() - t_silent < 10
            # input returns: the planner moves again
            drv.timer = node.create_timer(0.01, drv.publish)
            n1 = len(drv.cmds)
            assert spin_until(
                ex, lambda: any(math.hypot(c[1], c[2]) > 0 for c in drv.cmds[n1:]), 10
            )
    finally:
        planner.stop()


@pytest.mark.parametrize(
    "arg, name",
    [
        ("learner.alpha:=7.0", "alpha"),
        ("control_rate:=-3.0", "control_rate"),
        ("learner.bump_rule:=bounce", "bump_rule"),
    ],
)
def test_invalid_parameter_stops_the_node_naming_it(tmp_path, arg, name):
    p = start("planner", ["-p", arg], new_domain(), tmp_path / "planner.log")
    try:
        p.p.wait(30)
    finally:
        p.stop()
    out = p.output()
    assert p.p.returncode not in (0, None) and name in out, out


def test_planner_runs_without_sim_bridge_or_pybullet(tmp_path, box_file):
    """Imports of sim_bridge and pybullet fail in the planner's process; it still drives."""
    block = tmp_path / "block"
    (block / "sim_bridge").mkdir(parents=True)
    (block / "sim_bridge" / "__init__.py").write_text("raise ImportError('no simulator here')\n")
    (block / "pybullet.py").write_text("raise ImportError('no pybullet here')\n")
    dom = new_domain()
    task = box_file(rate=50.0)
    planner = start(
        "planner",
        ["-p", f"task_file:={task}", "--params-file", str(task)],
        dom,
        tmp_path / "planner.log",
        extra_env={"PYTHONPATH": str(block)},
    )
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node)
            assert spin_until(
                ex, lambda: sum(math.hypot(c[1], c[2]) > 0 for c in drv.cmds) > 20, 30
            ), planner.output()
    finally:
        planner.stop()
    import subprocess

    from rostest_util import BIN, ros_env

    r = subprocess.run(
        [str(BIN / "python"), "-c", "import pybullet"],
        capture_output=True,
        env=ros_env(dom, {"PYTHONPATH": str(block)}),
    )
    assert r.returncode != 0  # the block really was in place


def test_lockstep_run_ends_with_the_headless_codebook(tmp_path):
    """sim (lock-step, /clock) + planner (use_sim_time): same seed and configuration as the
    headless runner give the same codebook and Q, exactly — with merges every 4 trials and
    epsilon down to its floor by trial 10, so merging and the greedy phase are inside it."""
    dom = new_domain()
    trials = 25
    ck = tmp_path / "ros.npz"
    sim = start("sim", ["-p", "mode:=lockstep", "-p", "seed:=3"], dom, tmp_path / "sim.log")
    planner = start(
        "planner",
        [
            "-p",
            "use_sim_time:=true",
            "-p",
            "lockstep:=true",
            "-p",
            f"max_trials:={trials}",
            "-p",
            "exit_when_done:=true",
            "-p",
            f"save_path:={ck}",
            "-p",
            "seed:=3",
            "-p",
            "run.merge_every:=4",
            "-p",
            "learner.epsilon_decay_trials:=10",
        ],
        dom,
        tmp_path / "planner.log",
    )
    try:
        planner.p.wait(120)
    finally:
        planner.stop()
        sim.stop()
    assert ck.exists(), planner.output() + sim.output()
    ros = load(ck)
    cfg = run_config.load("open_maze").replace(merge_every=4).with_learner(epsilon_decay_trials=10)
    ref, res = train(cfg, seed=3, trials=trials)
    assert sum(r.merged for r in res) > 0 and res[-1].epsilon == pytest.approx(0.05)
    assert ros.trial == ref.trial == trials and ros.merges == ref.merges
    assert ros.total_steps == ref.total_steps
    np.testing.assert_array_equal(ros.codewords, ref.codewords)
    np.testing.assert_array_equal(ros.q, ref.q)


def test_lockstep_sim_holds_its_clock_until_answered_and_lets_one_period_pass_when_late(tmp_path):
    """Nobody answers: the sim publishes its first period again and again and its clock holds,
    so a first command sent long after (0.6 s, twelve idle_republish) still answers it and
    takes the step. Then silence: after cmd_wait one period passes without a command (logged
    as late), and the clock holds at it."""
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rosgraph_msgs.msg import Clock

    rate, wait = 10.0, 0.5
    dom = new_domain()
    sim = start("sim", ["-p", "mode:=lockstep", "-p", f"rate:={rate}", "-p", f"cmd_wait:={wait}",
                        "-p", "seed:=0"], dom, tmp_path / "sim.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            poses, clocks = [], []
            node.create_subscription(
                PoseStamped, "pose",
                lambda m: poses.append((ros_io.stamp_to_s(m.header.stamp), m.pose.position.y)),
                ros_io.LOCKSTEP_QOS,
            )  # fmt: skip
            node.create_subscription(Clock, "/clock",
                                     lambda m: clocks.append(ros_io.stamp_to_s(m.clock)),
                                     ros_io.LOCKSTEP_QOS)  # fmt: skip
            pub = node.create_publisher(TwistStamped, "cmd_vel", ros_io.LOCKSTEP_QOS)
            assert spin_until(ex, lambda: poses and pub.get_subscription_count(), 30), sim.output()
            spin_for(ex, 0.6)
            held = list(poses)
            assert len(held) >= 4 and {t for t, _ in held} == {1.0}, held
            assert set(clocks) == {1.0}, clocks
            cmd = TwistStamped()
            cmd.header.stamp = ros_io.s_to_stamp(1.0)
            cmd.twist.linear.y = 1.0  # North: the world steps (or bumps), and the clock ticks
            pub.publish(cmd)
            assert spin_until(ex, lambda: poses[-1][0] > 1.0, 10), poses
            assert poses[-1][0] == pytest.approx(1.0 + 1.0 / rate)
            spin_for(ex, wait + 1.0)  # no answer: one period passes after cmd_wait, no more
    finally:
        sim.stop()
    after = sorted({t for t, _ in poses if t > 1.0})
    assert after == pytest.approx([1.0 + 1.0 / rate, 1.0 + 2.0 / rate]), after
    from sim_bridge.worlds import from_param_file

    world = from_param_file(str(run_config.config_dir() / "open_maze.yaml"))
    try:  # the step the late command took: the world's own, from the same seed's start
        y0 = float(world.reset(seed=0)[0]["pose"][1])
        y1 = float(world.step(0)[0]["pose"][1])
    finally:
        world.close()
    assert held[0][1] == pytest.approx(y0)
    assert y1 > y0 and all(y == pytest.approx(y1) for t, y in poses if t > 1.0)
    assert max(clocks) == pytest.approx(1.0 + 2.0 / rate)
    assert "no command for t = 1.100 s" in sim.output()


def test_sim_publishes_its_world_once_latched(tmp_path):
    """A late subscriber still gets the maze as nav_msgs/OccupancyGrid, in metres, with the
    walls where the world has them."""
    from nav_msgs.msg import OccupancyGrid

    from sim_bridge.worlds import from_param_file

    dom = new_domain()
    sim = start("sim", [], dom, tmp_path / "sim.log")
    try:
        time.sleep(2.0)  # subscribe after it was published
        with probe_node(dom) as (node, ex):
            got = []
            node.create_subscription(OccupancyGrid, "map", got.append, ros_io.LATCHED_QOS)
            assert spin_until(ex, lambda: got, 20), sim.output()
    finally:
        sim.stop()
    world = from_param_file(str(run_config.config_dir() / "open_maze.yaml"))
    try:
        occ, x0, y0, res = world.occupancy()
        unit = world.unit
    finally:
        world.close()
    m = got[0]
    assert (m.info.height, m.info.width) == occ.shape and m.header.frame_id == "map"
    assert m.info.resolution == pytest.approx(res * unit)
    assert m.info.origin.position.x == pytest.approx(x0 * unit)
    np.testing.assert_array_equal(np.array(m.data).reshape(occ.shape) == 100, occ)
    assert occ.any() and not occ.all()


def test_sim_real_time_moves_while_commanded_and_stops_at_cmd_timeout(tmp_path):
    """One North command, then silence: the real-time sim steps at its rate while the command
    is fresh and stops cmd_timeout later, though the way North stays free for longer."""
    from geometry_msgs.msg import PoseStamped, TwistStamped

    from sim_bridge.worlds import from_param_file

    rate, timeout = 20.0, 0.25  # ~5 steps of 1 unit before the command goes stale
    world = from_param_file(str(run_config.config_dir() / "open_maze.yaml"))
    try:  # a seed whose start has at least 9 free cells North (the column x < 4 is free)
        for seed in range(200):
            obs, _ = world.reset(seed=seed)
            x, y = obs["pose"] / world.unit
            if x < 4 and y < 1:
                break
        else:
            pytest.fail("no start at the bottom of the free column")
    finally:
        world.close()
    dom = new_domain()
    sim = start("sim", ["-p", f"seed:={seed}", "-p", f"rate:={rate}", "-p",
                        f"cmd_timeout:={timeout}"], dom, tmp_path / "sim.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            poses = []
            node.create_subscription(PoseStamped, "pose",
                                     lambda m: poses.append((time.monotonic(), m.pose.position.y)),
                                     ros_io.SENSOR_QOS)  # fmt: skip
            pub = node.create_publisher(TwistStamped, "cmd_vel", ros_io.COMMAND_QOS)
            assert spin_until(ex, lambda: len(poses) > 3 and pub.get_subscription_count(), 30)
            cmd = TwistStamped()
            cmd.twist.linear.y = 0.5
            sent = time.monotonic()
            pub.publish(cmd)
            spin_for(ex, 2.0)
    finally:
        sim.stop()
    after = [(t, py) for t, py in poses if t >= sent]
    ys = [py / 0.5 for _, py in after]
    moves = sum(b > a + 0.5 for a, b in itertools.pairwise(ys))
    assert 2 <= moves <= timeout * rate + 2, (moves, ys)
    last_move = max(t for (_, a), (t, b) in itertools.pairwise(after) if b / 0.5 > a / 0.5 + 0.5)
    assert last_move - sent <= timeout + 0.3 and after[-1][0] - last_move >= 1.2
    assert ys[-1] < y + 9  # stopped by the timeout, not by a wall


_BUSY_NODE = """
import sys, time
from rclpy.node import Node
from std_msgs.msg import String
from tdavq_ros.nodes import ros_io

class Busy(Node):  # publishes from a 2 kHz timer and works in its subscription: a stop
    def __init__(self):  # lands inside a callback most of the time
        super().__init__("busy")
        self.declare_parameter("executor", sys.argv[1])
        self.pub = self.create_publisher(String, "busy", 10)
        self.create_subscription(String, "busy", lambda m: sum(range(2000)), 10)
        self.create_timer(0.0005, self.tick)
        self.ticks = 0

    def tick(self):
        self.ticks += 1
        if self.ticks == 50:
            print("ready", flush=True)
        sum(range(3000))
        self.pub.publish(String(data="x"))

def last_word(node):  # a final checkpoint's time
    time.sleep(0.8)
    print("exit", flush=True)

sys.exit(ros_io.run_node(Busy, "busy", [], on_exit=last_word))
"""


@pytest.mark.parametrize("executor", ["events", "single"])
def test_a_signal_inside_a_callback_stops_the_node_cleanly(tmp_path, executor):
    """SIGINT or SIGTERM (some twice, 0.45 s apart) at a random moment of a node that
    publishes at 2 kHz: exit 0, its on_exit runs whole, no traceback. (With rclpy's own signal
    handler the context is shut down under the running callback: "Failed to publish:
    publisher's context is invalid" in about half of such stops.)"""
    import random
    import signal
    import subprocess
    import sys

    from rostest_util import ros_env

    env, rng = ros_env(new_domain()), random.Random(7)
    for i in range(6):
        p = subprocess.Popen([sys.executable, "-c", _BUSY_NODE, executor], env=env, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
        try:
            assert p.stdout.readline() == "ready\n", p.stderr.read()
            time.sleep(rng.uniform(0.0, 0.3))
            sig = signal.SIGTERM if i % 2 else signal.SIGINT
            p.send_signal(sig)
            if i % 3 == 0:  # repeated within a second (a terminal's Ctrl-C and the demo's
                time.sleep(0.45)  # forwarded one), here during on_exit: the same stop
                p.send_signal(sig)
            so, se = p.communicate(timeout=10)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        assert p.returncode == 0 and "Traceback" not in se and so.endswith("exit\n"), (i, so, se)


_STUCK_NODE = """
import sys, time
from rclpy.node import Node
from tdavq_ros.nodes import ros_io

class Stuck(Node):  # its one callback never returns
    def __init__(self):
        super().__init__("stuck")
        self.declare_parameter("executor", sys.argv[1])
        self.create_timer(0.01, self.hang)

    def hang(self):
        print("stuck", flush=True)
        while True:
            time.sleep(0.01)

sys.exit(ros_io.run_node(Stuck, "stuck", [], on_exit=lambda n: print("exit", flush=True)))
"""


@pytest.mark.parametrize("executor", ["events", "single"])
def test_a_node_stuck_in_a_callback_stops_on_a_second_signal_a_second_later(tmp_path, executor):
    """The first SIGINT asks (the stuck callback never lets the spin see it); a second one two
    seconds later interrupts the callback: on_exit runs, the node exits 0, no
    traceback."""
    import signal
    import subprocess
    import sys

    from rostest_util import ros_env

    p = subprocess.Popen([sys.executable, "-c", _STUCK_NODE, executor], env=ros_env(new_domain()),
                         text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        assert p.stdout.readline() == "stuck\n", p.stderr.read()
        p.send_signal(signal.SIGINT)
        time.sleep(0.5)
        assert p.poll() is None  # stuck: the first signal cannot end it
        time.sleep(1.5)  # well past the 1 s in which a repeat is the same stop
        p.send_signal(signal.SIGINT)
        so, se = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0 and so.endswith("exit\n") and "Traceback" not in se, (so, se)


def test_a_free_running_clock_that_stops_stops_the_robot_and_is_said(tmp_path):
    """The planner on sim time beside a free-running sim that is then killed (SIGKILL): its
    timers stop with /clock, so a wall-clock watch commands zero, logs it and makes
    /diagnostics' control loop WARN "the sim clock has stopped"."""
    from geometry_msgs.msg import TwistStamped

    dom = new_domain()
    sim = start("sim", ["-p", "mode:=freerun", "-p", "rtf:=1.0"], dom, tmp_path / "sim.log")
    pl = start("planner", ["-p", "use_sim_time:=true", "-p", "input_timeout:=5.0", "-p",
                           f"save_path:={tmp_path / 'ck.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            diags, cmds = [], []
            node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
            node.create_subscription(
                TwistStamped, "cmd_vel",
                lambda m: cmds.append((time.monotonic(), m.twist.linear.x, m.twist.linear.y)),
                ros_io.COMMAND_QOS,
            )  # fmt: skip
            assert spin_until(ex, lambda: any(vx or vy for _, vx, vy in cmds), 30), pl.output()
            sim.p.kill()
            sim.p.wait(5)
            killed = time.monotonic()

            def stopped():
                for arr in diags[-2:]:
                    for st in arr.status:
                        level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
                        if st.name.endswith("control loop") and "has stopped" in st.message:
                            return level == 1
                return False

            assert spin_until(ex, stopped, 30), pl.output()
            # the stop and the status are two messages: wait for the stop itself (an event, so
            # a busy machine's late delivery does not read as a missing stop), then a while
            # longer for anything after it
            assert spin_until(ex, lambda: any(c[0] > killed and c[1:] == (0.0, 0.0)
                                              for c in cmds), 30), pl.output()  # fmt: skip
            spin_for(ex, 1.0)
    finally:
        pl.stop()
        sim.stop()
    after = [c for c in cmds if c[0] > killed]
    assert after and after[-1][1:] == (0.0, 0.0)  # the last word is a stop
    assert "/clock has not moved" in pl.output()
