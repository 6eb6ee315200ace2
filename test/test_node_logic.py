"""The planner's ROS-free pieces: what the input gate lets through, how resets are retried, and
inputs of any magnitude against the task and the learner (no rclpy here)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tdavq_ros.core import TDAVQ, LearnerConfig
from tdavq_ros.training import run_config
from tdavq_ros.training.input_gate import InputGate
from tdavq_ros.training.reset_loop import ResetLoop
from tdavq_ros.training.tasks import Task, TaskParams

PEG = TaskParams(
    kind="peg",
    unit=0.005,
    workspace=(0.0, -8.0, 64.0, 30.0),
    workspace_margin=1.0,
    max_force=100.0,
    max_torque=4.0,
)


def gate(**kw) -> InputGate:
    off = {"stale_after": 0.0, "max_future": 0.0, "max_pose_std": 0.0, **kw}
    return InputGate("map", Task(PEG).reject, **off)


def test_gate_rejects_each_kind_and_counts_it():
    g = gate(stale_after=0.5, max_future=1.0)
    now = 100.0
    ok = np.array([0.16, 0.05])
    cases = [
        ("pose", "odom", ok, now, "frame"),
        ("pose", "map", np.array([math.nan, 0.0]), now, "nan"),
        ("pose", "map", np.array([math.inf, 0.0]), now, "nan"),
        ("pose", "map", np.array([1e300, 0.0]), now, "workspace"),
        ("pose", "map", np.array([-0.006, 0.05]), now, "workspace"),  # 1.2 units left of 0
        ("wrench", "map", np.array([0.0, 150.0, 0.0]), now, "wrench"),
        ("wrench", "map", np.array([0.0, 0.0, -4.5]), now, "wrench"),
        ("pose", "map", ok, now - 0.6, "stale"),
        ("pose", "map", ok, now + 1.5, "future"),
        ("pose", "map", ok, math.nan, "nan"),
    ]
    for name, frame, v, st, reason in cases:
        assert g.why(name, frame, v, st, now) == reason, (name, v, st)
        assert g.check(name, frame, v, st, now) is False
    assert g.check("pose", "map", np.array([-0.004, 0.05]), now, now)  # inside the margin
    assert g.check("pose", "map", ok, now - 0.1, now) is False  # older than the last accepted
    assert g.rejected == {
        "nan": 3, "frame": 1, "orientation": 0, "uncertain": 0, "stale": 1, "future": 1,
        "order": 1, "workspace": 2, "wrench": 2, "learner": 0,
    }  # fmt: skip
    # every message that reached the gate is counted per input, accepted or not
    assert g.received == {"pose": 10, "wrench": 2}


def test_gate_forgets_a_silent_inputs_clock_and_skips_time_checks_before_a_clock():
    g = gate(stale_after=0.5, max_future=1.0)
    assert g.check("pose", "map", np.array([0.1, 0.1]), 50.0, 50.0)
    assert not g.check("pose", "map", np.array([0.1, 0.1]), 1.0, 50.2)  # a restarted driver
    g.forget("pose")
    assert g.check("pose", "map", np.array([0.1, 0.1]), 50.1, 50.2)
    assert g.check("pose", "map", np.array([0.1, 0.1]), 60.0, 0.0)  # sim time not yet set


def test_task_step_never_raises_and_the_learner_refuses_absurd_states():
    task = Task(PEG)
    task.reset({"pose": np.array([0.1, 0.1]), "wrench": np.zeros(3)})
    for v in (1e300, -1e300, 1e308, 5e-324):
        x, g, done, bumped = task.step({"pose": np.array([v, v]), "wrench": np.array([v] * 3)})
        assert x.shape == (5,) and math.isfinite(g)
    cfg = run_config.load("peg_in_hole").learner
    a = TDAVQ(cfg, seed=0)
    a.start_trial([0.1, 0.05, 0.0, 0.0, 0.0])
    q, steps = a.q.copy(), a.total_steps
    with pytest.raises(ValueError, match="component 0 = 1e\\+300 is out of range"):
        a.step(0.0, [1e300, 0.05, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="component 3"):
        a.step(0.0, [0.1, 0.05, 0.0, -1e7, 0.0])  # 2e6 scaled units
    assert a.total_steps == steps and a.n_cells == 1
    np.testing.assert_array_equal(a.q, q)
    a.step(0.0, [0.1, 0.05, 0.0, 0.0, 0.0])  # still learning from good input
    assert a.total_steps == steps + 1


class FakeFuture:
    def __init__(self) -> None:
        self._res = None
        self._done = False

    def done(self) -> bool:
        return self._done

    def result(self):
        return self._res

    def answer(self, success: bool, message: str = "") -> None:
        self._res = type("Resp", (), {"success": success, "message": message})()
        self._done = True


class Clock:
    t = 0.0

    def __call__(self) -> float:
        return self.t


def loop(mode: str, available: bool = True):
    clock, calls, cancelled, ready, errors = Clock(), [], [], [], []

    def call():
        if not available:
            return None
        calls.append(FakeFuture())
        return calls[-1]

    rl = ResetLoop(
        mode, 1.0, call, cancelled.append, lambda: ready.append(clock.t), errors.append, clock=clock
    )
    return rl, clock, calls, cancelled, ready, errors


def test_reset_without_an_answer_is_retried_with_backoff_then_recovers():
    rl, clock, calls, cancelled, ready, errors = loop("service")
    rl.begin()
    assert len(calls) == 1 and rl.active
    retries_at = []
    for _ in range(3):  # three calls that never answer
        start = clock.t
        while len(calls) == len(retries_at) + 1 and clock.t < start + 60:
            clock.t += 0.01
            rl.poll()
        retries_at.append(clock.t)
    assert len(cancelled) == 3 and rl.attempts == 3 and "no answer in 1 s" in rl.error
    gaps = np.diff([0.0, *retries_at])
    # each retry: the 1 s timeout plus a back-off of 0.25, 0.5, 1.0 s (within the 10 ms polls)
    assert gaps == pytest.approx([1.25, 1.5, 2.0], abs=0.03)
    assert not ready and len(errors) == 3
    calls[-1].answer(True)
    rl.answered(calls[-1])
    assert ready and not rl.active and rl.attempts == 0 and rl.error == ""
    rl.answered(calls[0])  # a late answer to a timed-out call changes nothing
    assert len(ready) == 1


def test_the_back_off_doubles_from_a_quarter_second_and_stops_at_ten():
    """Eight refusals in a row: the k-th retry waits min(0.25 * 2**(k-1), 10) s (the documented
    rule, written out here), so the back-off neither stops growing early nor runs past its cap."""
    rl, clock, calls, _, ready, _ = loop("service")
    rl.begin()
    waits = []
    for _ in range(8):
        calls[-1].answer(False, "cannot home")
        rl.answered(calls[-1])
        t0, n = clock.t, len(calls)
        while len(calls) == n and clock.t < t0 + 60:
            clock.t += 0.01
            rl.poll()
        waits.append(clock.t - t0)
    assert waits == pytest.approx([0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 10.0, 10.0], abs=0.015)
    assert rl.attempts == 8 and not ready


def test_a_failed_answer_backs_off_and_a_missing_service_is_called_once_it_appears():
    rl, clock, calls, _, ready, _ = loop("service")
    rl.begin()
    calls[0].answer(False, "cannot home: arm in collision")
    rl.answered(calls[0])
    assert rl.attempts == 1 and "cannot home" in rl.error and not ready
    for _ in range(24):  # the back-off: nothing for 0.25 s
        clock.t += 0.01
        rl.poll()
    assert len(calls) == 1
    clock.t += 0.02
    rl.poll()
    assert len(calls) == 2
    # a service that is not there: looked for at every poll, no failed attempt, no back-off
    clock2, made, errors, ready2, there = Clock(), [], [], [], [False]

    def call():
        if not there[0]:
            return None
        made.append(FakeFuture())
        return made[-1]

    rl2 = ResetLoop("service", 1.0, call, print, lambda: ready2.append(1), errors.append,
                    clock=clock2)  # fmt: skip
    rl2.begin()
    for _ in range(100):  # 5 s of polls every 50 ms
        clock2.t += 0.05
        rl2.poll()
    assert rl2.attempts == 0 and "not available" in rl2.error and not made and not ready2
    assert len(errors) == 1  # said once, not at every look
    there[0] = True
    clock2.t += 0.05
    rl2.poll()  # the first look after it appears calls it
    assert len(made) == 1
    made[0].answer(True)
    rl2.answered(made[0])
    assert ready2 and rl2.error == "" and not rl2.absent


def test_operator_and_none_modes():
    rl, _, calls, _, ready, _ = loop("operator")
    assert rl.operator_continue() is False  # nobody is waiting yet
    rl.begin()
    assert rl.waiting_operator and not calls and not ready
    assert rl.operator_continue() is True and ready and not rl.waiting_operator
    rl, _, calls, _, ready, _ = loop("none")
    rl.begin()
    assert ready and not calls and not rl.active
    with pytest.raises(ValueError, match="reset_mode"):
        ResetLoop("homing", 1.0, lambda: None, print, print)


def test_learner_config_refuses_a_bad_state_limit():
    with pytest.raises(ValueError, match="state_limit"):
        LearnerConfig(state_limit=0.0)


def test_a_ros_domain_another_process_holds_is_not_claimed_until_it_dies(tmp_path):
    """Domains for throw-away graphs are claimed machine-wide: a child holds one of a range of
    two; this process gets the other, then none (the error names the range); once the child is
    SIGKILLed its domain is free."""
    import subprocess
    import sys

    from tdavq_ros.nodes.domain import claim_domain, release_domain

    # a lock folder of this test's own: another suite running this test at once cannot meet it
    code = (
        "import sys, time; from pathlib import Path; from tdavq_ros.nodes.domain import "
        "claim_domain; print(claim_domain(low=230, high=231, folder=Path(sys.argv[1])), "
        "flush=True); time.sleep(60)"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        held = int(child.stdout.readline())
        mine = claim_domain(low=230, high=231, folder=tmp_path)
        assert {held, mine} == {230, 231}
        with pytest.raises(RuntimeError, match="230-231"):
            claim_domain(low=230, high=231, folder=tmp_path)
        child.kill()
        child.wait()
        assert claim_domain(low=230, high=231, folder=tmp_path) == held
        release_domain(mine)
        assert claim_domain(low=230, high=231, exclude={held}, folder=tmp_path) == mine
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        release_domain()


def test_a_domain_range_given_from_outside_is_the_only_one_claimed(tmp_path, monkeypatch):
    """``TDAVQ_DOMAINS=LOW-HIGH`` (a CI runner's share of the ids): every claim falls inside it,
    and a malformed range is refused with the variable's name."""
    from tdavq_ros.nodes.domain import claim_domain, domain_range, release_domain

    monkeypatch.setenv("TDAVQ_DOMAINS", "225-227")
    try:
        got = {claim_domain(folder=tmp_path) for _ in range(3)}
        assert got == {225, 226, 227}
        with pytest.raises(RuntimeError, match="225-227"):
            claim_domain(folder=tmp_path)
    finally:
        release_domain()
    assert domain_range({"TDAVQ_DOMAINS": " 7-7 "}) == (7, 7)
    assert domain_range({}) == (20, 220)
    for bad in ("7", "9-3", "a-b", "0-233", "-1-4"):
        with pytest.raises(ValueError, match=r"TDAVQ_DOMAINS=.*LOW-HIGH"):
            domain_range({"TDAVQ_DOMAINS": bad})


def test_gate_edges_exactly_at_each_limit_and_the_range_input():
    """A stamp exactly stale_after old or max_future ahead is still accepted (the limits are
    "more than"), an equal stamp is not out of order, 0 turns a check off, the clock checks
    run for any positive clock reading, forget drops one input only, and the range input
    (in the scanner's frame, its beams judged one by one) is judged by its stamp only."""
    ok = np.array([0.1, 0.1])
    g = gate(stale_after=0.5, max_future=1.0)
    assert g.why("pose", "map", ok, 99.5, 100.0) is None
    assert g.why("pose", "map", ok, 99.4999, 100.0) == "stale"
    assert g.why("pose", "map", ok, 101.0, 100.0) is None
    assert g.why("pose", "map", ok, 101.0001, 100.0) == "future"
    assert g.why("pose", "map", ok, 0.0, 0.5) is None and g.why("pose", "map", ok, -0.1, 0.5)
    assert g.why("pose", "map", ok, 5.0, 0.5) == "future"  # a clock below 1 s still counts
    off = gate()
    assert off.why("pose", "map", ok, -1e9, 100.0) is None  # stale_after 0: off
    assert off.why("pose", "map", ok, 1e9, 100.0) is None  # max_future 0: off
    assert g.check("pose", "map", ok, 99.8, 100.0) and g.check("wrench", "map", np.zeros(3),
                                                               99.8, 100.0)  # fmt: skip
    assert g.check("pose", "map", ok, 99.8, 100.0)  # the same stamp again: not out of order
    g.forget("pose")
    assert g.stamp == {"wrench": 99.8}
    assert g.why("range", "elsewhere", np.array([math.nan]), 99.8, 100.0) is None
    assert g.why("range", "elsewhere", np.array([0.5]), math.nan, 100.0) == "nan"
    assert g.why("range", "elsewhere", np.array([0.5]), 99.0, 100.0) == "stale"


def pose_msg_value(q=(0.0, 0.0, 0.0, 1.0), std=0.0, xy=(0.1, 0.1)) -> np.ndarray:
    """A pose as the node's converters make it: x, y, yaw, |q|^2, std."""
    x, y, z, w = q
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([*xy, yaw, x * x + y * y + z * z + w * w, std])


def test_gate_rejects_a_pose_whose_orientation_is_not_a_rotation_and_an_uncertain_one():
    """A quaternion off unit norm by more than 1 % of its squared norm, or not finite, is
    `orientation`; with max_pose_std, a position std above it (or NaN) is `uncertain`; both
    before the position is judged; a 2-element pose (headless) has neither check."""
    g = gate(max_pose_std=0.3)
    now = 100.0
    assert g.why("pose", "map", pose_msg_value(), now, now) is None
    h = math.sqrt(0.5)
    assert g.why("pose", "map", pose_msg_value((0.0, 0.0, h, h)), now, now) is None
    for q in [(0, 0, 0, 0), (0, 0, 0, 1.006), (math.nan, 0, 0, 1), (0, 0, math.inf, 1)]:
        assert g.why("pose", "map", pose_msg_value(q), now, now) == "orientation", q
    # the edge: |q|^2 = 1.01 passes, a hair above does not
    assert g.why("pose", "map", pose_msg_value((0, 0, 0, math.sqrt(1.01))), now, now) is None
    assert g.why("pose", "map", pose_msg_value((0, 0, 0, math.sqrt(1.0101))), now, now)
    assert g.why("pose", "map", pose_msg_value(std=0.3), now, now) is None
    assert g.why("pose", "map", pose_msg_value(std=0.3001), now, now) == "uncertain"
    assert g.why("pose", "map", pose_msg_value(std=math.nan), now, now) == "uncertain"
    assert gate().why("pose", "map", pose_msg_value(std=1e9), now, now) is None  # off
    # a bad orientation and a bad position: orientation is said first; the position after
    bad = pose_msg_value((0, 0, 0, 0), xy=(math.nan, 0.0))
    assert g.why("pose", "map", bad, now, now) == "orientation"
    assert g.why("pose", "map", pose_msg_value(xy=(math.nan, 0.0)), now, now) == "nan"
    assert g.why("pose", "map", np.array([0.1, 0.1]), now, now) is None
    g.check("pose", "map", pose_msg_value((0, 0, 0, 0)), now, now)
    g.check("pose", "map", pose_msg_value(std=1.0), now, now)
    assert (g.rejected["orientation"], g.rejected["uncertain"]) == (1, 1)


def test_gate_status_names_the_silent_inputs_and_counts_every_reason():
    from tdavq_ros.training.online_status import OK, WARN

    g = gate()
    g.check("pose", "odom", np.array([0.1, 0.1]), 1.0, 1.0)
    g.check("wrench", "map", np.zeros(3), 1.0, 1.0)
    s = g.status(["pose", "wrench"])
    assert s.name == "inputs" and s.level == WARN
    assert s.message == "silent: pose, wrench (zero velocity)"
    want = {"received_pose": 1, "received_wrench": 1, "silent": "pose,wrench"}
    reasons = ("nan", "frame", "orientation", "uncertain", "stale", "future", "order",
               "workspace", "wrench", "learner")  # fmt: skip
    want.update({f"rejected_{r}": int(r == "frame") for r in reasons})
    assert s.values == want
    quiet = g.status([])
    assert (quiet.level, quiet.message, quiet.values["silent"]) == (OK, "ok", "")


def test_reset_loop_states_messages_and_edges():
    """What /diagnostics and the log say in each state, in the loop's own words, and the
    edges: a timeout is "more than", a retry is due at its time, a stale or unwanted answer
    is ignored, an answer without a message is "no answer"."""
    from tdavq_ros.training.online_status import ERROR, OK, WARN

    with pytest.raises(ValueError) as e:
        ResetLoop("bounce", 1.0, lambda: None, print, print)
    assert str(e.value) == "reset_mode must be one of service, operator, none; got 'bounce'"

    clock, calls, ready, errors, infos = Clock(), [], [], [], []
    there = [False]

    def call():
        if not there[0]:
            return None
        calls.append(FakeFuture())
        return calls[-1]

    rl = ResetLoop("service", 1.0, call, lambda f: None, lambda: ready.append(clock.t),
                   errors.append, infos.append, clock=clock)  # fmt: skip
    assert (rl.active, rl.error, rl.waiting_operator, rl.absent) == (False, "", False, False)
    assert rl.status("running") == ("reset", OK, "running",
                                    {"mode": "service", "failed_attempts": 0,
                                     "waiting_operator": False})  # fmt: skip
    assert rl.operator_continue() is False
    rl.begin()
    assert errors == ["reset service not available: waiting for it"] and rl.absent is True
    assert rl.status("resetting").message == (
        "reset service not available (waiting for it); retrying (zero velocity)"
    )
    there[0] = True
    rl.poll()
    assert infos == ["reset service is there: calling it"] and rl.absent is False
    clock.t = 1.0  # exactly the timeout after the call: not yet given up
    rl.poll()
    assert len(calls) == 1 and rl.attempts == 0
    clock.t = 1.001
    rl.poll()
    assert rl.attempts == 1 and errors[-1] == (
        "reset service gave no answer in 1 s (attempt 1); retrying in 0.25 s"
    )
    s = rl.status("resetting")
    assert s.level == ERROR and s.values["failed_attempts"] == 1
    assert s.message == "reset service gave no answer in 1 s; retrying (zero velocity)"
    clock.t = 1.251  # the retry is due at 1.001 + 0.25
    rl.poll()
    assert len(calls) == 2
    rl.answered(calls[0])  # the timed-out call's late answer
    assert rl.active and rl.attempts == 1
    calls[1]._res, calls[1]._done = type("R", (), {"success": False})(), True
    rl.answered(calls[1])
    assert rl.error == "reset service failed: no answer" and rl.attempts == 2
    clock.t += 0.5
    rl.poll()
    calls[2].answer(False, "")
    rl.answered(calls[2])
    assert rl.error == "reset service failed: no answer"
    clock.t += 1.0
    rl.poll()
    calls[3].answer(True)
    rl.answered(calls[3])
    assert infos[-1] == "reset service answered after 3 failed attempts" and ready
    assert (rl.active, rl.error, rl.attempts, rl.absent) == (False, "", 0, False)
    rl.answered(calls[3])  # an answer when no reset is wanted: nothing happens
    assert len(ready) == 1

    op = ResetLoop("operator", 1.0, call, print, lambda: ready.append("op"))
    op.waiting_operator = True  # not active: nobody is waiting for a reset
    assert op.operator_continue() is False
    op.begin()
    s = op.status("resetting")
    assert (s.level, s.message) == (WARN, "waiting for a person: put the robot back, then "
                                          "call ~/continue")  # fmt: skip
    assert s.values == {"mode": "operator", "failed_attempts": 0, "waiting_operator": True}
    assert op.operator_continue() is True and op.waiting_operator is False and op.active is False


def test_the_task_rejects_poses_and_wrenches_just_past_each_limit():
    """The workspace box is the task's workspace widened by its margin, in metres
    ((0 - 1, -8 - 1, 64 + 1, 30 + 1) units of 5 mm); a pose on its edge passes and one a
    micrometre past any side is "workspace"; a force or torque at its limit passes and past it
    is "wrench" (each component on its own); a non-finite value anywhere is "nan"; a range
    reading is never judged."""
    task = Task(PEG)
    box = task._box
    assert box == pytest.approx((-0.005, -0.045, 0.325, 0.155))
    x0, y0, x1, y1 = box
    mid = ((x0 + x1) / 2, (y0 + y1) / 2)
    for edge in ((x0, mid[1]), (x1, mid[1]), (mid[0], y0), (mid[0], y1)):
        assert task.reject("pose", np.array(edge)) is None, edge
    for past in (
        (x0 - 1e-6, mid[1]),
        (x1 + 1e-6, mid[1]),
        (mid[0], y0 - 1e-6),
        (mid[0], y1 + 1e-6),
    ):
        assert task.reject("pose", np.array(past)) == "workspace", past
    for k, limit in ((0, 100.0), (1, 100.0), (2, 4.0)):
        for sign in (1, -1):
            w = np.zeros(3)
            w[k] = sign * limit
            assert task.reject("wrench", w) is None, w
            w[k] = sign * (limit + 1e-6)
            assert task.reject("wrench", w) == "wrench", w
    for bad in ([math.nan, 0.0], [0.0, math.inf], [-math.inf, math.inf]):
        assert task.reject("pose", np.array(bad)) == "nan"
    assert task.reject("wrench", np.array([0.0, math.nan, 0.0])) == "nan"
    # finite values whose sum overflows are absurd, not "nan"
    assert task.reject("pose", np.array([1e308, 1e308])) == "workspace"
    assert task.reject("range", np.array([1e9, -1e9])) is None
    free = Task(TaskParams(kind="peg", unit=0.005, workspace=(), max_force=0.0, max_torque=0.0))
    assert free.reject("pose", np.array([1e6, -1e6])) is None  # no workspace: no box
    assert free.reject("wrench", np.array([1e6, 1e6, 1e6])) is None  # 0: no limit
