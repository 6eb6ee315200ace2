"""What the planner says about itself in ``/diagnostics`` (``training/online_status.py``):
the control loop's missed ticks and rate, exactly, window by window; the learner, checkpoint
and fault statuses value for value; the keys against the table in docs/ros.md.

Expected counts are derived by hand in each docstring. The fake clocks read whole multiples of
``T = 1/128`` s (exact in binary), so no count sits on a rounding edge."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import pytest
from test_online import Rig

from tdavq_ros.training.online_status import (
    ERROR,
    OK,
    WARN,
    Faults,
    LoopStats,
    checkpoint_status,
    learner_status,
    throttled,
)
from tdavq_ros.training.trainer import Phase

DOCS = Path(__file__).resolve().parent.parent / "docs" / "ros.md"
T = 1.0 / 128  # the control period of these tests (s): 128 Hz


def _loop(st: LoopStats) -> tuple[int, str, dict]:
    s = st.status(128.0)
    return s.level, s.message, s.values


def test_missed_ticks_are_the_due_minus_the_run_in_each_window_and_in_total():
    """Tick k is due at ``origin + k T`` and counted once half a period has passed, so by time
    ``t`` the ticks due are ``1 + floor(t / T - 0.5)``.

    - before any tick: nothing due, nothing missed, 0 Hz;
    - window A, 100 ticks every 1.25 T (0.8 of the rate) read at 125 T: due 1 + floor(124.5)
      = 125, run 100: 25 missed, 20 %, ERROR, 100 / 125 T = 102.4 Hz;
    - window B, 100 ticks every T read at 225 T: due 225 - 125 = 100, run 100: none missed in
      the window, OK at 128 Hz; the total keeps 225 - 200 = 25;
    - window C, no tick, read at 226 T: one more due (226 - 225), none run: 100 %, ERROR; 26;
    - window D, a quarter period on: nothing falls due (1 + floor(225.75) = 226): OK, 0 Hz;
    - window E, read again at the same time (an empty span): OK, 0 Hz, no division by zero."""
    now = [0.0]
    st = LoopStats(False, clock=lambda: now[0])
    assert _loop(st) == (OK, "0.0 Hz, 0.0 % of ticks missed", {
        "target_rate": 128.0, "achieved_rate": "0.00", "ticks": 0, "missed_ticks": 0,
        "missed_in_window": 0, "missed_share": "0.0000", "latency_p50_ms": "nan",
        "latency_p99_ms": "nan"})  # fmt: skip
    for j in range(100):
        now[0] = j * 1.25 * T
        st.tick(T)
    now[0] = 125 * T
    level, msg, v = _loop(st)
    assert (level, msg) == (ERROR, "102.4 Hz, 20.0 % of ticks missed")
    assert (v["ticks"], v["missed_ticks"], v["missed_in_window"]) == (100, 25, 25)
    assert (v["missed_share"], v["achieved_rate"]) == ("0.2000", "102.40")
    for j in range(100):
        now[0] = (125 + j) * T
        st.tick(T)
    now[0] = 225 * T
    level, msg, v = _loop(st)
    assert (level, msg) == (OK, "128.0 Hz, 0.0 % of ticks missed")
    assert (v["ticks"], v["missed_ticks"], v["missed_in_window"]) == (200, 25, 0)
    now[0] = 226 * T
    level, msg, v = _loop(st)
    assert (level, msg) == (ERROR, "0.0 Hz, 100.0 % of ticks missed")
    assert (v["missed_ticks"], v["missed_in_window"], v["missed_share"]) == (26, 1, "1.0000")
    now[0] = 226.25 * T
    level, msg, v = _loop(st)
    assert (level, msg, v["missed_ticks"], v["missed_in_window"]) == (
        OK, "0.0 Hz, 0.0 % of ticks missed", 26, 0)  # fmt: skip
    assert _loop(st)[:2] == (OK, "0.0 Hz, 0.0 % of ticks missed")


def test_a_tick_in_flight_is_not_missed_until_half_a_period_past_its_time():
    """One tick at 0: read at 0.25 T and at 1.25 T nothing is missed (tick 1, due at T, is in
    flight until 1.5 T: 1 + floor(1.25 - 0.5) = 1 due); at 1.5 T it is (2 due, 1 run)."""
    now = [0.0]
    st = LoopStats(False, clock=lambda: now[0])
    st.tick(T)
    got = []
    for t in (0.25, 1.25, 1.5):
        now[0] = t * T
        got.append(st.missed())
    assert got == [0, 0, 1]


LEVELS = [(100, "0.0000", OK), (99, "0.0100", OK), (98, "0.0200", WARN), (90, "0.1000", WARN),
          (89, "0.1100", ERROR)]  # fmt: skip


@pytest.mark.parametrize("run, share, level", LEVELS)
def test_the_level_is_warn_above_one_percent_missed_and_error_above_ten(run, share, level):
    """``run`` ticks on time, then nothing until 100 T: 1 + floor(99.5) = 100 due, so
    100 - run missed. Exactly 1 % is not above 1 % (OK), exactly 10 % is WARN."""
    now = [0.0]
    st = LoopStats(False, clock=lambda: now[0])
    for k in range(run):
        now[0] = k * T
        st.tick(T)
    now[0] = 100 * T
    got = st.status(128.0)
    assert (got.values["missed_share"], got.level) == (share, level)
    assert got.values["missed_ticks"] == 100 - run


def test_the_total_keeps_what_was_missed_before_a_pause_and_nothing_falls_due_while_inactive():
    """100 ticks every 1.25 T from 0, a stall to 127 T, deactivation there: due by then
    1 + floor(126.5) = 127, run 100, so 27 missed, kept. Fifty seconds inactive (6400 T) miss
    nothing. Re-activated, 100 ticks every 1.25 T from 6600 T, read at 6725 T: the window's due
    1 + floor(124.5) = 125, run 100: 25 more, 52 in all. Re-activation without a pause (the
    session always pauses) keeps what was missed by the last tick, at 6600 + 99 * 1.25 T:
    due 1 + floor(123.25) = 124, run 100, so 24 and 27 + 24 = 51 in all."""
    now = [0.0]
    st = LoopStats(False, clock=lambda: now[0])
    st.restart()  # the first activation: nothing to keep
    for j in range(100):
        now[0] = j * 1.25 * T
        st.tick(T)
    now[0] = 127 * T
    st.pause()
    now[0] += 6400 * T
    assert st.missed() == 27
    st.restart()
    for j in range(100):
        now[0] = (6600 + j * 1.25) * T
        st.tick(T)
    now[0] = 6725 * T
    v = st.status(128.0).values
    assert (v["missed_ticks"], v["missed_in_window"], v["missed_share"]) == (52, 25, "0.2000")
    now[0] = 9000 * T  # a stall the restart does not count: it keeps the last tick's 24
    st.restart()
    assert st.missed() == 51
    assert st.status(128.0).values["missed_ticks"] == 51


def test_lock_step_is_never_behind_and_says_so():
    now = [0.0]
    st = LoopStats(True, clock=lambda: now[0])
    st.tick(T)
    now[0] = 1000 * T
    level, msg, v = _loop(st)
    assert (level, msg, v["missed_ticks"], v["ticks"]) == (
        OK, "lock-step: a tick per period of the sim", 0, 1)  # fmt: skip


def test_a_stopped_sim_clock_is_a_warning_that_says_the_robot_stopped():
    st = LoopStats(False)
    st.clock_stopped = True
    s = st.status(50.0)
    assert (s.level, s.message) == (WARN, "the sim clock (/clock) has stopped: robot stopped")


def test_latency_is_from_the_last_input_heard_over_the_last_window_of_commands():
    """A command before any input has no latency. Then 3000 commands at 1, 2, ..., 3000 ms
    after an input heard at 1 s, with the session's window of 2000, show the percentiles of
    1001..3000 ms (numpy's linear ones: p50 2000.5, p99 1001 + 0.99 * 1999)."""
    clock = [0.5]
    st = LoopStats(False, clock=lambda: clock[0])
    st.sent()
    assert st.status(100.0).values["latency_p50_ms"] == "nan"
    clock[0] = 1.0
    st.heard()
    for k in range(1, 3001):
        clock[0] = 1.0 + k * 1e-3
        st.sent()
    got = st.status(100.0).values
    assert float(got["latency_p50_ms"]) == pytest.approx(2000.5, abs=1e-3)
    assert float(got["latency_p99_ms"]) == pytest.approx(1001 + 0.99 * 1999, abs=1e-3)


def test_a_fault_is_an_error_for_hold_seconds_then_counted_only():
    f = Faults()  # the session's: an error for 30 s (docs/ros.md)
    s = f.status(0.0)
    assert (s.level, s.message, s.values) == (OK, "none recently",
                                              {"callback_errors": 0, "last_error": ""})  # fmt: skip
    text = f.record("on_pose", ValueError("boom"), 10.0)
    assert text == "on_pose: ValueError: boom"
    s = f.status(39.9)
    assert (s.name, s.level, s.message, s.values) == (
        "faults", ERROR, text, {"callback_errors": 1, "last_error": text})  # fmt: skip
    s = f.status(40.0)  # 30 s after: no longer recent
    assert (s.level, s.message, s.values["callback_errors"]) == (OK, "none recently", 1)


def _trainer(results: list[bool], phase: Phase = Phase.RUNNING, budget: int | None = 200,
             start: int = 0, frozen: bool = False) -> SimpleNamespace:  # fmt: skip
    agent = SimpleNamespace(trial=start + len(results), n_cells=7, epsilon=0.12345, frozen=frozen)
    rs = [SimpleNamespace(success=x) for x in results]
    return SimpleNamespace(agent=agent, results=rs, phase=phase, budget=budget, start_trial=start)


def test_the_learner_status_counts_success_over_the_last_100_trials_only():
    """150 trials: the first 50 succeed, then 30 of the last 100 (the first 30 of them): 0.300
    (the last 101 would give 31/101, the last 50 none). It says what the planner is doing:
    learning, evaluating, or done (WARN: the robot stands), with the run's own budget."""
    tr = _trainer([True] * 50 + [True] * 30 + [False] * 70)
    s = learner_status(tr)
    assert (s.name, s.level, s.message) == (
        "learner", OK, "learning: trial 150, 7 cells, budget 200 trials")  # fmt: skip
    assert s.values == {"trial": 150, "cells": 7, "epsilon": "0.123", "state": "running",
                        "success_last100": "0.300", "done": False, "run_started_at": 0,
                        "budget": 200, "frozen": False}  # fmt: skip
    s = learner_status(_trainer([], Phase.DONE, budget=10030, start=10000))
    assert (s.values["success_last100"], s.values["state"], s.values["done"]) == (
        "0.000", "done", True)  # fmt: skip
    assert s.level == WARN and s.message == (
        "done at trial 10000: the run's budget (30 trials) is spent, the robot stands"
    )
    s = learner_status(_trainer([True], budget=None, start=500, frozen=True))
    assert s.message == "evaluating (nothing learnt): trial 501, 7 cells, budget no limit"
    assert (s.values["run_started_at"], s.values["budget"], s.values["frozen"]) == (500, "", True)


def test_the_checkpoint_status_names_the_failed_write_first():
    saver = SimpleNamespace(path="/run/ck.npz", saved_trial=12, failures=0, last_write_s=0.0123,
                            last_error="")  # fmt: skip
    log = SimpleNamespace(last_error="", rows=12, failures=0)
    s = checkpoint_status(saver, log)
    assert (s.name, s.level, s.message) == ("checkpoint", OK, "trial 12")
    assert s.values == {"path": "/run/ck.npz", "saved_trial": 12, "failures": 0,
                        "last_write_ms": "12.30", "last_error": "", "log_rows": 12,
                        "log_failures": 0}  # fmt: skip
    log.last_error, log.failures = "OSError: disk full", 1
    s = checkpoint_status(saver, log)
    assert (s.level, s.message) == (ERROR, "trial log not written: OSError: disk full")
    saver.last_error, saver.failures = "PermissionError: denied", 2
    s = checkpoint_status(saver, log)
    assert (s.level, s.message) == (ERROR, "not written: PermissionError: denied")
    assert (s.values["failures"], s.values["log_failures"]) == (2, 1)


def test_a_flood_of_kinds_resets_the_throttle_after_256_kinds():
    """The throttle remembers at most 257 kinds: a new kind that finds more than 256 clears
    them (a flood of distinct messages cannot grow it without bound). Kinds differ in letters
    (digits are one kind)."""
    got, now = [], [0.0]
    log = throttled(got.append, 5.0, clock=lambda: now[0])
    kinds = ["".join(chr(97 + (k // 26**i) % 26) for i in range(3)) for k in range(300)]
    for k in kinds[:257]:  # the first kind, then 256 more: 257 remembered, none cleared
        log(k)
    log(kinds[0])
    assert got == kinds[:257]  # the first kind is still held back
    log(kinds[257])  # finds 257 > 256: cleared, then remembered
    log(kinds[0])
    assert got[-2:] == [kinds[257], kinds[0]]


def _documented_keys() -> dict[str, list[str]]:
    """The ``/diagnostics`` table of docs/ros.md: status -> its keys, in order."""
    text = DOCS.read_text()
    table = text[text.index("| status | level | message | keys |") :]
    rows = {}
    for line in table.splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = re.findall(r"`([^`]+)`", cells[3])
    return rows


def test_the_statuses_and_their_keys_are_the_ones_docs_ros_md_lists(tmp_path):
    """The planner's statuses, in order, with exactly the documented keys (a maze: one input,
    pose; the node adds the ``topic_`` keys to the inputs' status)."""
    r = Rig(tmp_path)
    r.session.activate()
    for _ in range(30):
        r.step()
    doc = _documented_keys()
    got = r.session.statuses()
    assert [s.name for s in got] == list(doc)
    for s in got:
        want = [k.replace("<input>", "pose") for k in doc[s.name] if not k.startswith("topic_")]
        assert list(s.values) == want, s.name


def test_a_deactivated_session_keeps_the_ticks_its_loop_missed_before_it_stopped(tmp_path):
    """Ten ticks on time (0 .. 9 periods), a stall to 20 periods, deactivation: 1 + floor(19.5)
    = 20 due, 10 run, so 10 missed; inactive for 980 periods and re-activated, the total still
    says 10 (as of the last tick it would say none: the stall would vanish)."""
    r = Rig(tmp_path)
    s = r.session
    now = [0.0]
    s.stats.clock = lambda: now[0]
    s.activate()
    p = s.period
    for k in range(10):
        now[0] = k * p
        s.tick(r.stamp)
    now[0] = 20 * p
    s.deactivate()
    now[0] = 1000 * p
    s.activate()
    loop = {x.name: x for x in s.statuses()}["control loop"]
    assert loop.values["missed_ticks"] == 10


def test_a_loop_on_a_free_running_clock_that_falls_behind_is_counted_at_its_level(tmp_path):
    """Sim time (use_sim_time, no lockstep): the session's loop counts on the ROS clock. A
    timer that ticks every 1.25 periods of sim time (0.8 of the rate) misses a fifth of the
    due ticks: ERROR, said in numbers, never as lock-step; every 1.05 periods: WARN (the share
    missed is 1 - 1/every of the window's due ticks)."""
    for every, level in ((1.25, ERROR), (1.05, WARN)):
        r = Rig(tmp_path, sim_time=True)
        s = r.session
        s.activate()
        s.statuses()  # the first window opens
        period = s.period
        for k in range(1, 401):
            r.wall.t = 100.0 + k * every * period
            s.tick(r.wall.t)
        st = next(x for x in s.statuses() if x.name == "control loop")
        assert st.level == level and "lock-step" not in st.message, st
        assert float(st.values["missed_share"]) == pytest.approx(1 - 1 / every, abs=0.005)
        assert int(st.values["missed_ticks"]) >= 0.03 * 400
