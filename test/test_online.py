"""The online session (what the planner node holds) without ROS: failure paths with a fake wall
clock, fake reset futures and poses fed by hand."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from tdavq_ros.core import load, save
from tdavq_ros.training import run_config
from tdavq_ros.training.motion import MoveLimits
from tdavq_ros.training.motion.scan import Scan
from tdavq_ros.training.online import STOP, OnlineSession
from tdavq_ros.training.online_status import ERROR, OK, WARN, Hooks
from tdavq_ros.training.settings import PlannerSettings
from tdavq_ros.training.trainer import Phase
from tdavq_ros.training.trial_log import read_metrics

BOX = """
tdavq_planner:
  ros__parameters:
    task:
      kind: maze
      unit: 0.5
      step: 1.0
      goal: [16.0, 16.0, 20.0, 20.0]
      workspace: [0.0, 0.0, 20.0, 20.0]
    learner:
      chi: 0.4
      delta: 1.5
      epsilon_start: 0.2
      epsilon_end: 0.2
    run:
      trials: 1000
      max_steps: 4
"""


class Wall:
    """A wall clock the test moves by hand."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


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


class Rig:
    """A session on the box task, a robot that moves one step per commanded action (a wall at
    the box's edges), and a log of what the session said."""

    def __init__(
        self, tmp_path, reset="answer", lockstep=False, background=False, sim_time=False,
        **settings,
    ) -> None:  # fmt: skip
        path = tmp_path / "box.yaml"
        path.write_text(BOX)
        self.cfg = run_config.load(path)
        self.wall = Wall()
        self.calls: list[FakeFuture] = []
        self.cancelled: list[FakeFuture] = []
        self.trials: list = []
        self.logs: list[str] = []
        self.reset_mode = reset
        s = PlannerSettings(
            save_path=str(tmp_path / "run.npz"), input_timeout=0.5, control_rate=100.0, **settings
        )  # a control period of 0.01 s: the rig's poses come every 0.01 s
        self.decisions: list = []
        log = self.logs.append
        hooks = Hooks(trial=self.trials.append, decision=self.decisions.append, info=log,
                      warn=log, error=log)  # fmt: skip
        self.session = OnlineSession(
            self.cfg,
            s,
            lockstep=lockstep,
            sim_time=sim_time,
            call_reset=self.call,
            cancel_reset=self.cancelled.append,
            hooks=hooks,
            wall=self.wall,
            background=background,
        )
        self.pos = np.array([1.25, 1.25])
        self.stamp = 1.0

    def call(self):
        if self.reset_mode == "absent":
            return None
        f = FakeFuture()
        self.calls.append(f)
        if self.reset_mode == "answer":
            f.answer(True)
            self.pos = np.array([1.25, 1.25])
        return f

    def pose(self, pose=None):
        """The robot's pose arrives (stamped 0.01 s after the last one)."""
        self.stamp += 0.01
        self.wall.t += 0.01
        p = self.pos if pose is None else np.asarray(pose, dtype=float)
        return self.session.on_input("pose", "map", p, self.stamp, self.stamp)

    def move(self, v):
        if v != STOP and v is not None:
            d = np.array(v[:2]) / math.hypot(*v)
            self.pos = np.clip(self.pos + 0.5 * d, 0.25, 9.75)

    def into_trial(self):
        """Step until a trial runs and has taken at least one decision."""
        s = self.session
        while not (s.trainer.phase.value == "running" and s.agent.trial_steps >= 1):
            self.step()

    def step(self):
        """One control period: a pose arrives, the tick commands, the robot moves, resets poll."""
        self.pose()
        v = self.session.tick(self.stamp)
        self.session.trials.poll_reset()
        for f in self.calls:
            if f.done() and not getattr(f, "seen", False):
                f.seen = True
                self.session.trials.reset_answered(f)
        self.move(v)
        return v


def level(session, name: str) -> int:
    return next(s.level for s in session.statuses() if s.name == name)


def test_trials_run_end_and_reset_through_the_service(tmp_path):
    r = Rig(tmp_path)
    r.session.activate()
    for _ in range(40):
        r.step()
    assert len(r.trials) >= 5 and len(r.calls) >= 5
    assert [t.trial for t in r.trials] == list(range(1, len(r.trials) + 1))
    assert all(t.steps == 4 or t.success for t in r.trials)  # max_steps 4


def test_a_silent_input_stops_the_robot_aborts_the_trial_and_input_restarts_it(tmp_path):
    r = Rig(tmp_path)
    r.session.activate()
    r.into_trial()
    n = len(r.trials)
    r.wall.t += 0.6  # no input for longer than input_timeout (0.5 s)
    assert r.session.tick(r.stamp) == STOP
    assert r.trials[n].end == "aborted" and r.session.silent == ["pose"]
    assert level(r.session, "inputs") == WARN and any("input silent" in m for m in r.logs)
    assert r.session.tick(r.stamp) == STOP  # still silent: still stopped
    for _ in range(10):  # input returns: reset, then a new trial moves the robot
        v = r.step()
    assert v != STOP and level(r.session, "inputs") == OK and r.session.silent == []


def test_a_reset_that_never_answers_is_cancelled_retried_with_backoff_and_recovers(tmp_path):
    r = Rig(tmp_path, reset="hang", reset_timeout=1.0)
    r.session.activate()
    while not r.calls:
        r.step()
    assert r.session.trainer.phase.value == "resetting"
    t_call = r.wall.t
    for _ in range(200):  # 2 s of control periods
        assert r.step() == STOP  # nothing moves while the world is not reset
    # the first call timed out after 1 s and was cancelled; the retry came 0.25 s later
    assert r.cancelled and r.cancelled[0] is r.calls[0] and len(r.calls) == 2
    assert level(r.session, "reset") == ERROR
    assert r.session.trials.resets.attempts == 1 and r.wall.t - t_call >= 1.25
    r.calls[-1].answer(True)
    moving = [r.step() for _ in range(5)]
    assert any(v != STOP for v in moving) and level(r.session, "reset") == OK


def test_operator_mode_waits_for_continue_and_refuses_it_when_nobody_waits(tmp_path):
    r = Rig(tmp_path, reset_mode="operator")
    r.session.activate()
    ok, msg = r.session.trials.operator_continue()
    assert not ok and "not waiting for a person" in msg
    while not r.trials:
        r.step()
    for _ in range(50):
        assert r.step() == STOP and len(r.trials) == 1
    assert level(r.session, "reset") == WARN and not r.calls
    ok, msg = r.session.trials.operator_continue()
    assert ok and "trial 2 starts" in msg
    assert any(r.step() != STOP for _ in range(3))


def test_bad_input_is_counted_by_reason_and_never_reaches_the_learner(tmp_path):
    r = Rig(tmp_path)
    r.session.activate()
    for _ in range(5):
        r.step()
    q, steps = r.session.agent.q.copy(), r.session.agent.total_steps
    assert r.pose([math.nan, 1.0]) is None
    assert r.session.on_input("pose", "odom", r.pos, r.stamp + 1, r.stamp + 1) is None
    assert r.pose([1e300, 1.0]) is None  # outside the workspace
    g = r.session.gate.rejected
    assert (g["nan"], g["frame"], g["workspace"]) == (1, 1, 1)
    assert r.session.agent.total_steps == steps
    np.testing.assert_array_equal(r.session.agent.q, q)


def test_a_failing_callback_shows_at_error_for_30_s(tmp_path):
    r = Rig(tmp_path)
    r.session.fault("tick", RuntimeError("planted"))
    assert level(r.session, "faults") == ERROR and r.session.faults.count == 1
    r.wall.t += 29.0
    assert level(r.session, "faults") == ERROR
    r.wall.t += 2.0
    assert level(r.session, "faults") == OK
    assert any("planted" in m for m in r.logs)


def test_killed_and_resumed_the_run_continues_its_trial_numbers(tmp_path):
    r = Rig(tmp_path)
    r.session.activate()
    while len(r.trials) < 4:
        r.step()
    r.step()  # into trial 5; then "killed": no finish, nothing more written
    saved = load(tmp_path / "run.npz").trial
    assert saved == 4
    r2 = Rig(tmp_path, resume=True)
    assert r2.session.agent.trial == 4 and any("resuming" in m for m in r2.logs)
    r2.session.activate()
    while len(r2.trials) < 2:
        r2.step()
    assert [t.trial for t in r2.trials] == [5, 6]
    assert read_metrics(tmp_path / "run.trials.csv")["trial"].tolist() == [1, 2, 3, 4, 5, 6]


def test_lock_step_ticks_once_per_clock_period(tmp_path):
    r = Rig(tmp_path, lockstep=True)
    r.session.activate()
    v = r.session.on_input("pose", "map", r.pos, 2.0, 2.0)
    assert v is not None  # a new period's observation: a tick
    assert r.session.on_input("pose", "map", r.pos, 2.0, 2.0) is None  # the same period again
    assert r.session.on_input("pose", "map", r.pos, 2.1, 2.1) is not None
    assert r.session.stats.ticks == 2


def test_run_time_settings_apply_at_once_or_are_refused(tmp_path):
    r = Rig(tmp_path, speed=2.0)
    r.session.activate()
    v = next(v for v in (r.step() for _ in range(20)) if v != STOP)
    assert math.hypot(*v) == pytest.approx(2.0)
    assert r.session.check("max_speed", 0.5) is None
    r.session.apply("max_speed", 0.5)  # the running move is clamped at once
    assert math.hypot(*r.session.motion.command(r.stamp)) == pytest.approx(0.5)
    r.session.deactivate()
    assert "epsilon_end" in r.session.check("learner.epsilon_end", 2.0)
    assert "epsilon_schedule" in r.session.check("learner.epsilon_schedule", "bogus")
    assert "merge_every" in r.session.check("run.merge_every", -1)
    r.session.apply("learner.rho", 0.2)
    assert r.session.agent.config.rho == 0.2 and r.session.cfg.learner.rho == 0.2
    r.session.apply("max_trials", 2)
    r.session.activate()
    for _ in range(40):
        r.step()
    assert len(r.trials) == 2 and r.session.trainer.phase.value == "done"


def test_save_during_a_trial_answers_at_its_end_and_between_trials_at_once(tmp_path):
    r = Rig(tmp_path)
    got = []
    r.session.trials.save(lambda ok, msg: got.append((ok, msg)))  # between trials: now
    assert got and got[0][0] and "at trial 0" in got[0][1]
    r.session.activate()
    while r.session.trainer.phase.value != "running":
        r.step()
    r.session.trials.save(lambda ok, msg: got.append((ok, msg)))
    assert len(got) == 1  # waits for the trial's end
    while not r.trials:
        r.step()
    assert len(got) == 2 and got[1][0] and "at trial 1" in got[1][1]


def test_after_activation_nothing_moves_until_an_input_is_heard_anew(tmp_path):
    """An observation from before the pause is not acted on, however recent."""
    r = Rig(tmp_path)
    r.session.activate()
    r.into_trial()
    assert r.session.deactivate() is True  # the running trial is aborted
    assert r.session.tick(r.stamp) is None  # inactive: nothing is published at all
    r.wall.t += 0.1  # well inside input_timeout
    r.session.activate()
    assert r.session.tick(r.stamp) == STOP and r.session.silent == ["pose"]
    assert any(r.step() != STOP for _ in range(5))


@pytest.mark.parametrize("answer_first", [True, False])
def test_lock_step_starts_the_next_trial_on_the_reset_observation_whichever_comes_first(
    tmp_path, answer_first
):
    """The period that ends a trial is answered only after the reset, and the sim's reset opens
    a new period: the next trial starts on the post-reset pose, never on a pre-reset one,
    whether the reset's answer or the reset observation reaches the planner first."""
    r = Rig(tmp_path, reset="hang", lockstep=True)
    starts = []
    reset = r.session.task.reset
    r.session.task.reset = lambda obs: starts.append(obs["pose"].copy()) or reset(obs)
    r.session.activate()
    t = 1.0
    while not r.calls:  # periods until the first trial ends and the reset is called
        t += 0.1
        v = r.session.on_input("pose", "map", r.pos, t, t)
        r.move(v)
    assert v is None  # the period that ended the trial is not answered yet
    after = np.array([3.25, 3.25])  # where the reset puts the robot
    t_reset = t + 0.1  # the sim's reset opens a new period
    if answer_first:
        r.calls[0].answer(True)
        v, stamp = r.session.reset_answered(r.calls[0])
        assert stamp == t and v == STOP  # the old period: no trial starts on it
        v = r.session.on_input("pose", "map", after, t_reset, t_reset)
    else:
        assert r.session.on_input("pose", "map", after, t_reset, t_reset) is None  # waits
        r.calls[0].answer(True)
        v, stamp = r.session.reset_answered(r.calls[0])
        assert stamp == t_reset
    assert v != STOP and len(starts) == 2
    np.testing.assert_array_equal(starts[1], after)


@pytest.mark.parametrize("lockstep", [True, False])
def test_a_trial_starts_after_the_last_one_is_on_disk_and_lock_step_waits_for_it(
    tmp_path, lockstep
):
    """The writer of the ended trial is held at a gate when the reset's observation comes.
    Real time: the robot stands (STOP) until the write is done. Lock-step: that period starts
    the trial, once the write is done (the sim waits for the answer), so the run does not
    depend on how long the disk takes."""
    r = Rig(tmp_path, reset="hang", lockstep=lockstep, background=True)
    gate, held = threading.Event(), threading.Event()
    saver = r.session.trainer.saver
    sync = saver.before_write

    def slow_disk():
        held.set()
        assert gate.wait(10.0)
        sync()

    r.session.activate()
    t = 1.0
    while not r.calls:  # the first trial: its first write is not held yet
        t += 0.01
        v = r.session.on_input("pose", "map", r.pos, t, t)
        v = r.session.tick(t) if not lockstep else v
        r.move(v)
    saver.flush()
    saver.before_write = slow_disk
    r.calls[0].answer(True)
    r.session.reset_answered(r.calls[0])
    r.calls.clear()
    while not r.calls:  # the second trial ends; its write is held
        t += 0.01
        v = r.session.on_input("pose", "map", r.pos, t, t)
        v = r.session.tick(t) if not lockstep else v
        r.move(v)
    assert held.wait(5.0) and saver.busy
    r.calls[0].answer(True)
    r.session.reset_answered(r.calls[0])
    t += 0.01  # the reset's observation, a new period
    if lockstep:
        threading.Timer(0.2, gate.set).start()
        v = r.session.on_input("pose", "map", r.pos, t, t)
        assert v is not None and v != STOP  # this period starts trial 3
        assert saver.saved_trial == 2 and r.session.trainer.phase is Phase.RUNNING
    else:
        r.session.on_input("pose", "map", r.pos, t, t)
        assert r.session.tick(t) == STOP and r.session.trainer.phase is Phase.WAITING
        gate.set()
        saver.flush()
        t += 0.01
        r.session.on_input("pose", "map", r.pos, t, t)
        assert r.session.tick(t) != STOP and r.session.trainer.phase is Phase.RUNNING
        assert saver.saved_trial == 2


def test_a_failing_decision_stops_the_robot_is_retried_on_each_pose_and_recovers(tmp_path):
    r = Rig(tmp_path)
    r.session.activate()
    r.into_trial()
    real, calls = r.session.trainer.observe, []

    def boom(obs, blocked=None):
        calls.append(1)
        raise RuntimeError("planted")

    r.session.trainer.observe = boom
    faults = 0
    for _ in range(20):  # the node's guard: a raising tick is a fault and a zero command
        try:
            v = r.step()
        except RuntimeError as e:
            r.session.fault("tick", e)
            faults += 1
            v = STOP
        assert v == STOP or not calls  # once the decision failed, nothing moves
    assert faults == len(calls) >= 10  # tried again on every new pose
    r.session.trainer.observe = real
    n = len(r.trials)
    for _ in range(30):
        r.step()
    assert len(r.trials) > n and r.session.faults.count == faults


def test_merge_and_save_requests_answer_at_once_and_act_at_the_trial_boundary(tmp_path):
    r = Rig(tmp_path)
    ok, msg = r.session.trials.merge_request()  # between trials: now
    assert ok and msg.startswith("merged now: cells before 0, after 0"), msg
    r.session.activate()
    r.into_trial()
    ok, msg = r.session.trials.merge_request()
    assert ok and msg.startswith("merge at the end of trial 1 "), msg
    ok, msg = r.session.trials.save_request()
    assert ok and msg == "save at the end of trial 1 (the result is logged)"
    merges = sum(m.startswith("~/merge: cells before") for m in r.logs)
    assert merges == 1  # the one done between trials; this one waits for the trial's end
    while not r.trials:
        r.step()
    assert sum(m.startswith("~/merge: cells before") for m in r.logs) == 2
    assert any(m.startswith("~/save: saved") and "at trial 1" in m for m in r.logs)
    assert load(tmp_path / "run.npz").trial == 1


def test_every_run_time_setting_reaches_the_part_that_uses_it(tmp_path):
    """Each setting ``apply`` takes lands where it acts, and only there: the learner's (its
    epsilon recomputed between trials, left alone inside one), the merge cadence, the save
    cadence, the trial budget, the reset timeout, the input gate's clock limits, and the
    move limits."""
    r = Rig(tmp_path)
    s, tr, a = r.session, r.session.trainer, r.session.agent
    s.apply("learner.epsilon_start", 0.6)
    assert a.config.epsilon_start == 0.6 and s.cfg.learner.epsilon_start == 0.6
    assert a.epsilon == a.config.epsilon(a.trial) == 0.6  # between trials: at once
    s.apply("run.merge_every", 7)
    assert tr.merge_every == 7 and s.cfg.merge_every == 7
    s.apply("save_every", 3)
    assert tr.save_every == 3 and s.s.save_every == 3
    s.apply("reset_timeout", 4.5)
    assert s.trials.resets.timeout == 4.5
    s.apply("stale_after", 0.25)
    s.apply("max_future", 0.75)
    assert (s.gate.stale_after, s.gate.max_future) == (0.25, 0.75)
    s.apply("speed", 3.0)
    assert s.motion.limits.speed == 3.0 and s.s.speed == 3.0
    s.apply("max_trials", 5)
    assert tr.budget == 5
    s.apply("max_pose_std", 0.4)
    assert s.gate.max_pose_std == 0.4
    s.apply("lattice_state", False)
    assert s.s.lattice_state is False
    lim = s.motion.limits
    for name, value, field, want in [
        ("rotate_to_heading_angular_vel", 2.5, "angular_speed", 2.5),
        ("max_angular_accel", 1.5, "angular_accel", 1.5),
        ("rotate_to_heading_min_angle", 0.3, "min_angle", 0.3),
        ("allow_reversing", True, "reverse", True),
        ("robot_radius", 0.2, "radius", 0.2),
        ("move_target", "step", "back_up", False),  # a step move does not back up
        ("stall_time", 0.7, "stall_time", 0.7),
        ("step_timeout", 9.0, "step_timeout", 9.0),
        ("reach", 0.8, "reach", 0.8),
        ("min_progress", 0.2, "min_progress", 0.2),
        ("accel", 4.0, "accel", 4.0),
        ("max_speed", 2.0, "speed", 2.0),
        ("contact_force", 3.0, "contact_force", 3.0),
        ("approach_velocity_scaling_dist", 0.2, "approach", 0.2),
        ("min_approach_linear_velocity", 0.1, "approach_floor", 0.1),
        ("halt_time", 0.3, "halt", 0.3),
    ]:
        assert getattr(lim, field) != want, name  # a real change
        s.apply(name, value)
        lim = s.motion.limits
        assert getattr(lim, field) == want, name
    s.activate()
    while tr.phase.value != "running":
        r.step()
    eps = a.epsilon
    s.apply("learner.epsilon_start", 0.1)  # inside a trial: the next trial's epsilon
    assert a.config.epsilon_start == 0.1 and a.epsilon == eps
    # the cadences act: a trial ends, and merges and saves follow the new numbers
    while len(r.trials) < 3:
        r.step()
    assert tr.saver.saved_trial == 3


def test_every_run_time_setting_has_a_test_of_where_it_lands():
    """The run-time settings the test above (or another named here) applies: a new one that
    nobody checks fails here, so no ``ros2 param set`` is answered "successful" and ignored."""
    import importlib
    import inspect

    from tdavq_ros.core import schema

    src = inspect.getsource(test_every_run_time_setting_reaches_the_part_that_uses_it)
    elsewhere = {  # setting -> the test that shows it acting
        "learner.rho": "test_merge_and_save_answers_say_the_counts_and_the_failures",
        "input_timeout": "test_a_silent_input_stops_the_robot_aborts_the_trial_and_input_"
                         "restarts_it",
        "snapshot_every": "test_the_codebook_is_published_every_snapshot_every_trials_and_"
                          "merges_are_logged",
        "stop_distance": "test_stop_distance_cannot_be_turned_on_at_run_time_without_a_scan_"
                         "subscribed",
        "relocalization_jump": "test_localization::test_the_localisers_limits_apply_at_run_time",
        "map_pose_travel": "test_localization::test_the_localisers_limits_apply_at_run_time",
        "relocation_traces": "test_localization::"
                             "test_a_relocalisation_keeps_or_clears_the_traces_as_relocation_"
                             "traces_says",
    }  # fmt: skip
    names = {n for n in schema.runtime(PlannerSettings)}
    names |= {f"learner.{n}" for n in schema.runtime(run_config.LearnerConfig)}
    names |= {f"run.{n}" for n in schema.runtime(run_config.RunParams)}
    untested = {n for n in names if f'"{n}"' not in src and n not in elsewhere}
    learner_schedule = {"learner.epsilon_end", "learner.epsilon_decay_trials",
                        "learner.epsilon_schedule"}  # the schedule: as epsilon_start  # fmt: skip
    assert untested <= learner_schedule, untested
    for test in elsewhere.values():
        module, _, name = test.rpartition("::")
        assert name in (vars(importlib.import_module(module)) if module else globals()), test


def test_merge_and_save_answers_say_the_counts_and_the_failures(tmp_path):
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    while len(r.trials) < 3:
        r.step()
    assert s.trainer.phase.value != "running"  # between trials
    s.apply("learner.rho", 1e9)  # every nearest-neighbour pair merges
    before = s.agent.n_cells
    ok, msg = s.trials.merge_request()
    assert ok and s.agent.n_cells < before
    assert msg == f"merged now: cells before {before}, after {s.agent.n_cells}"
    assert r.logs[-1] == f"~/merge: cells before {before}, after {s.agent.n_cells}"
    ok, msg = s.trials.save_request()
    assert ok and msg == f"saved {tmp_path / 'run.npz'} at trial 3 ({s.agent.n_cells} cells)"

    def boom():
        raise RuntimeError("no snapshot")

    s.trainer.save_now = boom
    ok, msg = s.trials.save_request()
    assert (ok, msg) == (False, "save failed: RuntimeError: no snapshot")
    assert r.logs[-1] == "~/save: save failed: RuntimeError: no snapshot"
    s.trials.trainer.agent = object()  # a learner without a codebook (the grid)
    assert s.trials.merge_request() == (False, "the grid learner has no codebook to merge")


def test_each_decision_tells_the_learner_whether_its_move_was_blocked(tmp_path):
    """The box's walls stop the robot: a move into one ends blocked, and the learner's next
    step is told so (``blocked=True``, the bump); a move that reached is not a bump; the
    decisions carry the number of the trial they belong to."""
    r = Rig(tmp_path)
    s = r.session
    told = []
    observe = s.trainer.observe

    def spy(obs, blocked=None):
        told.append(blocked)
        return observe(obs, blocked)

    s.trainer.observe = spy
    s.activate()
    for _ in range(400):
        r.step()
        if len(r.trials) >= 4 and any(d.outcome == "blocked" for d in r.decisions):
            break
    outcomes = [d.outcome for d in r.decisions]
    assert "blocked" in outcomes and "reached" in outcomes, outcomes
    # the first observe of a trial starts it (nothing to tell); every later one follows a move
    following = [b for b in told if b is not None]
    assert following == [o != "reached" for o in outcomes[: len(following)]]
    assert len(following) >= len(outcomes) - 1
    ends = {t.trial: t.steps for t in r.trials}
    for trial, steps in ends.items():
        assert sum(d.trial == trial for d in r.decisions) == steps, (trial, steps)


def test_the_codebook_is_published_every_snapshot_every_trials_and_merges_are_logged(tmp_path):
    """With snapshot_every 2 and a merge after every second trial (rho so large that every
    nearest pair merges): the codebook goes out after trials 2, 4, 6 (and after each merge
    done at once); each trial that merged is logged with its counts, the others are not; the
    budget's end is logged and published."""
    r = Rig(tmp_path, snapshot_every=2, max_trials=6)
    published, done = [], []
    r.session.hooks.codebook = lambda: published.append(r.session.agent.trial)
    r.session.hooks.done = lambda: done.append(r.session.agent.trial)
    r.session.apply("learner.rho", 1e9)
    r.session.apply("run.merge_every", 2)
    r.session.activate()
    for _ in range(200):
        r.step()
        if done:
            break
    assert [t.trial for t in r.trials] == [1, 2, 3, 4, 5, 6] and done == [6]
    assert published[:3] == [2, 4, 6] and published[3:] == [6]  # + the final one at the end
    merged = {t.trial: t.merged for t in r.trials}
    for t in r.trials:
        said = [m for m in r.logs if m.startswith(f"trial {t.trial} (")]
        if merged[t.trial]:
            assert len(said) == 1 and said[0].endswith(f", merged away {t.merged} cells"), said
            ok = sum(x.success for x in r.trials[: t.trial]) / t.trial
            assert f"success over last {t.trial} {ok:.0%}" in said[0]
        else:
            assert said == [], said
    assert any(merged.values())
    assert r.logs[-1].startswith("done after 6 trials; checkpoint ")


def test_real_time_moves_run_on_the_nodes_clock_and_at_one_step_per_period(tmp_path):
    """In real time a move is timed by when its poses arrived, not by their header stamps (a
    driver's own clock, here 0.08 s behind): a move into a wall ends blocked after the stall
    window, not timed out; the commanded speed is one task step per control period."""
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    lag = 0.08  # close to step_timeout (10 moves of 0.01 s): a stamp-timed move times out

    def late_pose():
        r.stamp += 0.01
        r.wall.t += 0.01
        return s.on_input("pose", "map", r.pos, r.stamp - lag, r.stamp)

    speeds = []
    for _ in range(400):
        late_pose()
        v = s.tick(r.stamp)
        s.trials.poll_reset()
        for f in r.calls:
            if f.done() and not getattr(f, "seen", False):
                f.seen = True
                s.trials.reset_answered(f)
        if v not in (None, STOP):
            speeds.append(math.hypot(*v))
        r.move(v)
        if len(r.trials) >= 3 and any(d.outcome == "blocked" for d in r.decisions):
            break
    outcomes = [d.outcome for d in r.decisions]
    assert "blocked" in outcomes and "timeout" not in outcomes, outcomes
    # 0.5 m per step at 100 Hz: 50 m/s (the rig's robot jumps a step per command)
    assert speeds and max(speeds) == pytest.approx(0.5 * 100.0)


def test_a_lockstep_sim_whose_clock_starts_at_zero_is_answered_from_its_first_period(tmp_path):
    """Every complete observation of a new period is a tick, from the first one on a clock
    that starts at 0 (no period is taken for one already answered), counted once each."""
    r = Rig(tmp_path, lockstep=True)
    r.stamp, r.wall.t = 0.0, 0.0
    r.session.activate()
    answers = [r.pose() for _ in range(5)]
    assert all(v is not None and math.hypot(*v) == pytest.approx(50.0) for v in answers)
    assert (r.session.seq, r.session.stepped_seq) == (5, 5)
    assert r.session.last_tick == pytest.approx(0.05)
    # the same period's observation again (a duplicate) is no new tick
    assert r.session.on_input("pose", "map", r.pos, r.stamp, r.stamp) is None


def test_the_reset_and_operator_messages_word_for_word(tmp_path):
    r = Rig(tmp_path, reset="hang", reset_timeout=1.0)
    r.session.activate()
    while not r.calls:
        r.step()
    for _ in range(150):  # past the 1 s timeout
        r.step()
    assert ("reset service /tdavq_sim/reset gave no answer in 1 s (attempt 1); retrying in "
            "0.25 s (robot stopped)") in r.logs  # fmt: skip
    (tmp_path / "o").mkdir()
    o = Rig(tmp_path / "o", reset_mode="operator")
    o.session.activate()
    assert o.session.trials.active and not o.session.trials.closing
    while not o.trials:
        o.step()
    assert o.logs[-1] == (
        f"trial {len(o.trials)} ended: waiting for a person to put the robot back and call "
        "~/continue"
    )


# -- edges the training mutation run named ------------------------------------------------------


def _peg_session(tmp_path, lockstep=True):
    cfg = run_config.load("peg_in_hole")
    s = PlannerSettings(save_path=str(tmp_path / "peg.npz"), control_rate=10.0)
    return OnlineSession(cfg, s, lockstep=lockstep, call_reset=lambda: None,
                         cancel_reset=lambda f: None, background=False)  # fmt: skip


def test_lock_step_ticks_only_once_every_needed_input_of_the_period_has_come(tmp_path):
    """The peg needs pose and wrench: a period's pose alone (its wrench still the last
    period's) is no tick; the tick is the second of the two to arrive, whichever it is."""
    s = _peg_session(tmp_path)
    s.activate()
    pose, wrench = np.array([0.16, 0.01]), np.zeros(3)
    assert s.on_input("pose", "map", pose, 1.0, 1.0) is None  # no wrench yet
    assert s.on_input("wrench", "map", wrench, 1.0, 1.0) is not None  # complete: the tick
    assert s.on_input("pose", "map", pose, 1.1, 1.1) is None  # wrench of 1.0 only
    assert s.on_input("wrench", "map", wrench, 1.1, 1.1) is not None
    assert s.on_input("wrench", "map", wrench, 1.2, 1.2) is None  # pose of 1.1 only
    assert s.on_input("pose", "map", pose, 1.2, 1.2) is not None
    assert s.seq == 3 and s.last_tick == 1.2


def test_lock_step_moves_are_timed_by_the_observations_stamp_not_the_callers_clock(tmp_path):
    """In lock-step the planner's clock (``now``) may lag the period's stamp; a move starts
    and ends at the stamps of the observations it was decided and judged on."""
    r = Rig(tmp_path, lockstep=True)
    r.session.activate()
    stamps = []
    for k in range(1, 12):
        t = 1.0 + 0.01 * k
        stamps.append(t)
        v = r.session.on_input("pose", "map", r.pos, t, t - 0.004)  # the clock 4 ms behind
        r.move(v)
    assert r.decisions, "no move ended"
    for d in r.decisions:
        assert d.t_start in stamps and d.t_end in stamps, d


def test_silence_is_strictly_longer_than_input_timeout_and_a_new_driver_may_restart_its_clock(
    tmp_path,
):
    """Silent only past ``input_timeout`` (0.5 s; exactly 0.5 s is not silent); the warning
    names the input and the trial aborted; between trials a silent input stops the robot and
    starts no trial; afterwards the gate accepts a pose stamped before the last one (a
    restarted driver's clock)."""
    r = Rig(tmp_path)
    r.session.activate()
    r.into_trial()
    r.wall.t = r.session.heard["pose"] + 0.5
    assert r.session.check_silence() is False
    r.wall.t += 1e-6
    trial = r.session.agent.trial + 1
    assert r.session.check_silence() is True
    assert f"input silent for 0.5 s (pose): robot stopped, trial {trial} aborted" in r.logs
    # the abort's reset is answered; a pose arrives, then silence: no trial starts on it
    for f in r.calls:
        r.session.trials.reset_answered(f)
    assert r.session.trainer.phase is Phase.WAITING
    old = r.stamp
    r.stamp -= 5.0  # a driver restarted with its clock behind: not "order"
    r.pose()
    assert r.session.gate.rejected["order"] == 0 and r.session.latest["pose"] is not None
    r.wall.t += 0.6
    assert r.session.tick(old) == STOP and r.session.trainer.phase is Phase.WAITING


def test_lock_step_a_tick_clears_the_silence_a_watchdog_found(tmp_path):
    r = Rig(tmp_path, lockstep=True)
    r.session.activate()
    r.pose()
    r.wall.t += 0.6
    assert r.session.check_silence() and r.session.silent == ["pose"]
    assert level(r.session, "inputs") == WARN
    r.pose()  # the next period (its answer waits for the abort's reset)
    assert r.session.silent == [] and level(r.session, "inputs") == OK


def test_lock_step_silence_counts_from_the_planners_answer_not_its_own_waits(tmp_path):
    """Lock-step: the sim speaks only after the planner's answer. A tick whose work took 2 s
    of wall time (a slow checkpoint write at a trial's start) is not the sim's silence: the
    watchdog right after finds none, and finds it once the sim stays silent for longer than
    input_timeout after the answer. A period waiting for a hung reset is never silence."""
    r = Rig(tmp_path, lockstep=True)
    r.session.activate()
    observe = r.session.trainer.observe

    def slow(*a, **k):
        r.wall.t += 2.0  # 4 x input_timeout inside the planner's own tick
        return observe(*a, **k)

    r.session.trainer.observe = slow
    assert r.pose() is not None and r.session.trainer.phase is Phase.RUNNING
    assert not r.session.check_silence() and r.session.trainer.phase is Phase.RUNNING
    r.wall.t += 0.6  # now the sim has been silent 0.6 s since the answer
    assert r.session.check_silence() and r.session.trainer.phase is not Phase.RUNNING
    (tmp_path / "h").mkdir()
    h = Rig(tmp_path / "h", reset="hang", lockstep=True)
    h.session.activate()
    while not h.calls:
        h.move(h.pose())
    assert h.session.pending is not None
    h.wall.t += 60.0
    assert not h.session.check_silence() and h.session.silent == []
    h.calls[0].answer(True)  # the reset is done: the waiting period is answered now
    assert h.session.reset_answered(h.calls[0]) is not None
    assert not h.session.check_silence()
    h.pose()  # the next period starts the trial
    assert h.session.trainer.phase is Phase.RUNNING


def test_a_lock_step_planner_activated_beside_a_silent_sim_finds_it_silent(tmp_path):
    """Activation forgets every earlier message and answer and counts silence from itself: a
    watchdog that runs before the sim's held period arrives again finds no silence (its stop,
    stamped with that period, would answer it: one period would pass with the robot standing);
    with no period heard for input_timeout after it, every needed input is silent; the first
    period's observation ends it. Real time finds the inputs silent at once."""
    r = Rig(tmp_path, lockstep=True)
    r.pose()  # heard while inactive: forgotten at activation
    r.session.deactivate()
    r.session.activate()
    assert not r.session.check_silence() and r.session.silent == []
    r.wall.t += 0.6  # input_timeout (0.5 s) after activation, nothing heard
    assert r.session.check_silence()
    assert r.session.silent == list(r.session.task.needs)
    assert r.pose() is not None  # the first period: heard and answered
    assert not r.session.check_silence() and r.session.silent == []
    r.wall.t += 0.4  # under input_timeout (0.5 s) since the answer
    assert not r.session.check_silence()
    r.wall.t += 0.2
    assert r.session.check_silence()
    (tmp_path / "rt").mkdir()
    rt = Rig(tmp_path / "rt")
    rt.session.activate()
    assert rt.session.check_silence() and rt.session.silent == list(rt.session.task.needs)


def test_a_reset_answer_publishes_only_the_period_that_waited_for_it(tmp_path):
    """Real time never has a waiting period: an answer publishes nothing. Lock-step: a failed
    reset (retried) publishes nothing yet; the successful one answers the waiting period with
    its stamp."""
    r = Rig(tmp_path, reset="hang")
    r.session.activate()
    while not r.calls:
        r.step()
    r.calls[0].answer(True)
    assert r.session.reset_answered(r.calls[0]) is None  # real time: nothing waits
    (tmp_path / "l").mkdir()
    ls = Rig(tmp_path / "l", reset="hang", lockstep=True)
    ls.session.activate()
    t = 1.0
    while not ls.calls:
        t += 0.01
        ls.move(ls.session.on_input("pose", "map", ls.pos, t, t))
    ls.calls[0].answer(False, "motor fault")
    assert ls.session.reset_answered(ls.calls[0]) is None  # still resetting: the period waits
    assert ls.session.pending == t
    ls.wall.t += 60.0
    ls.session.trials.poll_reset()  # the back-off over: called again
    assert len(ls.calls) == 2
    ls.calls[1].answer(True)
    v, stamp = ls.session.reset_answered(ls.calls[1])
    assert stamp == t and v == STOP and ls.session.pending is None


def test_setting_max_trials_to_0_means_the_task_files_trials_and_motion_limits_keep_the_period(
    tmp_path,
):
    r = Rig(tmp_path)
    s = r.session
    s.apply("max_trials", 0)
    assert s.trainer.budget == r.cfg.trials == 1000
    s.apply("stall_time", 0.0)  # automatic: a multiple of one move at one step per period
    want = MoveLimits.of(s.s, s.step_m, 0.01, lattice=True)  # a maze: lattice moves
    assert s.motion.limits == want and s.motion.limits.speed == pytest.approx(0.5 / 0.01)


def test_the_statuses_carry_the_target_rate_the_phase_and_the_failing_callback(tmp_path):
    r = Rig(tmp_path)
    st = {x.name: x for x in r.session.statuses()}
    assert st["control loop"].values["target_rate"] == 100.0
    assert (st["reset"].level, st["reset"].message) == (OK, "waiting")
    r.session.fault("on_pose", ValueError("boom"))
    assert r.logs[-1] == "callback failed (1 so far), robot stopped: on_pose: ValueError: boom"


def _progress(trial, end, results, cells, eps, merged=0):
    """The progress line, computed here from the trial results."""
    recent = results[-100:]
    ok = sum(x.success for x in recent) / len(recent)
    tail = f", merged away {merged} cells" if merged else ""
    return (f"trial {trial} ({end}): success over last {len(recent)} {ok:.0%}, {cells} cells, "
            f"eps {eps:.2f}{tail}")  # fmt: skip


def test_progress_is_logged_every_100_trials_and_at_each_merge_and_abort_word_for_word(tmp_path):
    r = Rig(tmp_path)
    s = r.session
    lines = []
    s.hooks.info = lines.append
    s.activate()
    tr = s.trainer
    while len(r.trials) < 99:
        r.step()
    for k in range(0, 99, 3):  # the box's trials never succeed: mark a third as successes
        tr.results[k].success = True
    while len(r.trials) < 101:
        r.step()
    got = [m for m in lines if m.startswith("trial ")]
    assert got == [_progress(100, r.trials[99].end, tr.results[:100], r.trials[99].cells, 0.2)]
    s.apply("run.merge_every", 1)
    s.apply("learner.rho", 1e9)  # every pair merges: the next trial's end merges cells away
    lines.clear()
    while len(r.trials) < 102:
        r.step()
    res = r.trials[101]
    assert res.merged > 0
    want = _progress(102, res.end, tr.results, res.cells, 0.2, res.merged)
    assert [m for m in lines if m.startswith("trial ")] == [want]
    s.apply("run.merge_every", 0)
    r.into_trial()
    lines.clear()
    r.wall.t += 0.6  # silent: trial 103 aborted
    s.tick(r.stamp)
    res = r.trials[102]
    assert res.end == "aborted" and len(tr.results) == 103
    assert [m for m in lines if m.startswith("trial ")] == [
        _progress(103, "aborted", tr.results, res.cells, 0.2)
    ]


def test_the_operator_merge_and_save_answers_word_for_word(tmp_path):
    r = Rig(tmp_path, reset_mode="operator")
    s = r.session
    s.activate()
    assert s.trials.operator_continue() == (
        False, "not waiting for a person (phase waiting, reset_mode operator)"
    )  # fmt: skip
    r.step()
    cells = s.agent.n_cells
    assert s.trials.operator_continue() == (
        False, "not waiting for a person (phase running, reset_mode operator)"
    )  # fmt: skip
    assert s.trials.merge_request() == (
        True, f"merge at the end of trial 1 ({cells} cells now; the result is logged)"
    )  # fmt: skip


def test_a_save_logs_info_when_written_and_error_when_the_disk_fails_or_hangs(
    tmp_path, monkeypatch
):
    from tdavq_ros.training import autosave, trial_cycle

    r = Rig(tmp_path)
    s = r.session
    info, error = [], []
    s.hooks.info, s.hooks.error = info.append, error.append
    ok, msg = s.trials.save_request()
    assert ok and info == [f"~/save: {msg}"] and not error

    def full(arrays, path):
        raise OSError("disk full")

    monkeypatch.setattr(autosave, "write", full)
    ok, msg = s.trials.save_request()
    assert (ok, msg) == (False, "save failed: OSError: disk full")
    assert error[-1] == "~/save: save failed: OSError: disk full" and len(info) == 1
    monkeypatch.undo()
    # a write that never ends: after SAVE_WAIT the answer says so, never "saved"
    (tmp_path / "bg").mkdir()
    r = Rig(tmp_path / "bg", background=True)
    gate = threading.Event()
    saver = r.session.trainer.saver
    saver.before_write = lambda: gate.wait(10.0)
    monkeypatch.setattr(trial_cycle, "SAVE_WAIT", 0.2)
    ok, msg = r.session.trials.save_request()
    gate.set()
    assert (ok, msg) == (False, "save failed: the write did not end within 0.2 s")
    saver.flush()


def test_finish_writes_every_finished_trial_aborts_the_open_one_and_is_done_once(tmp_path):
    """With no autosave (save_every 0) nothing is on disk during the run; ``finish`` aborts the
    open trial, writes the checkpoint and the log, and ignores what comes after it."""
    r = Rig(tmp_path, save_every=0)
    s = r.session
    s.activate()
    while len(r.trials) < 3:
        r.step()
    r.into_trial()
    assert not (tmp_path / "run.npz").exists()
    s.finish()
    ck = load(tmp_path / "run.npz")
    log = read_metrics(tmp_path / "run.trials.csv")
    assert ck.trial == 4 == len(log["trial"]) and log["trial"][-1] == 4
    assert len(r.trials) == 3  # the abort at the end is not reported as a trial of the run
    s.finish()  # again: nothing more
    assert load(tmp_path / "run.npz").trial == 4
    # autosaved after every trial: the open trial is dropped, the files keep the finished ones
    (tmp_path / "every").mkdir()
    r = Rig(tmp_path / "every")
    r.session.activate()
    while len(r.trials) < 3:
        r.step()
    r.into_trial()
    r.session.finish()
    log = read_metrics(tmp_path / "every" / "run.trials.csv")
    assert load(tmp_path / "every" / "run.npz").trial == 3 == len(log["trial"])


def test_a_refused_decision_keeps_its_outcome_for_the_next_pose_wherever_the_robot_is(tmp_path):
    """The learner refuses the state that ends a reached move: the robot stands and the
    outcome is held; the next pose gets it (blocked False) even though the robot has been
    pushed back to where the move began, where the move itself would not count as reached."""
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    r.into_trial()
    real, seen = s.trainer.observe, []

    def once(obs, blocked=None):
        seen.append(blocked)
        if len(seen) == 1:
            raise ValueError("refused")
        return real(obs, blocked)

    s.trainer.observe = once
    start = s.motion.move
    x0 = np.array([start.x0, start.y0])
    v = STOP
    while not seen:  # the move runs until it ends and the learner is asked (and refuses)
        v = r.step()
    assert v == STOP and s.motion.held == "reached" and s.gate.rejected["learner"] == 1
    v = r.session.on_input("pose", "map", x0, r.stamp + 0.01, r.stamp + 0.01)
    v = s.tick(r.stamp + 0.01)
    assert seen == [False, False] and s.motion.held is None


def test_a_contact_force_against_the_move_ends_it_blocked_in_the_session(tmp_path):
    """Peg, ``contact_force`` 1 N: a wrench of 10 N against the move's direction ends the move
    blocked on that period's observation; the learner is told it was blocked."""
    cfg = run_config.load("peg_in_hole")
    s = PlannerSettings(save_path=str(tmp_path / "peg.npz"), control_rate=10.0,
                        contact_force=1.0)  # fmt: skip
    got = []
    sess = OnlineSession(cfg, s, lockstep=True, call_reset=lambda: None,
                         cancel_reset=lambda f: None, background=False,
                         hooks=Hooks(decision=got.append))  # fmt: skip
    sess.activate()
    pose = np.array([0.16, 0.01])
    sess.on_input("pose", "map", pose, 1.0, 1.0)
    assert sess.on_input("wrench", "map", np.zeros(3), 1.0, 1.0) is not None  # trial 1 starts
    dx, dy = sess.motion.move.dx, sess.motion.move.dy
    sess.on_input("pose", "map", pose, 1.1, 1.1)
    sess.on_input("wrench", "map", np.array([-10.0 * dx, -10.0 * dy, 0.0]), 1.1, 1.1)
    assert [d.outcome for d in got] == ["blocked"] and got[0].t_end == 1.1


def test_a_session_writes_in_the_background_by_default_and_reports_a_failing_write(
    tmp_path, monkeypatch
):
    from tdavq_ros.training import autosave

    errors = []
    cfg = run_config.load(_box(tmp_path))
    s = OnlineSession(cfg, PlannerSettings(save_path=str(tmp_path / "b.npz")), lockstep=False,
                      call_reset=lambda: None, cancel_reset=lambda f: None,
                      hooks=Hooks(error=errors.append))  # fmt: skip
    saver = s.trainer.saver
    assert saver.background and saver._thread is not None and saver._thread.name == "tdavq-autosave"
    assert saver._thread.daemon  # a run that never closes it still lets the process exit

    def full(arrays, path):
        raise OSError("disk full")

    monkeypatch.setattr(autosave, "write", full)
    saver.save(s.agent)
    saver.flush()
    assert errors == [f"checkpoint {tmp_path / 'b.npz'} not written (trial 0): disk full"]
    saver.close()


def _box(tmp_path):
    p = tmp_path / "box.yaml"
    p.write_text(BOX)
    return p


def test_nothing_moves_before_activation_and_the_first_pose_after_it_starts_a_trial(tmp_path):
    r = Rig(tmp_path)
    assert r.session.tick(r.stamp) is None  # inactive: nothing published
    (tmp_path / "l").mkdir()
    ls = Rig(tmp_path / "l", lockstep=True)
    assert ls.pose() is None and ls.session.trainer.phase is Phase.WAITING
    r.session.activate()
    r.pose()
    assert r.session.tick(r.stamp) != STOP  # the first pose after activation: trial 1 moves
    assert r.session.trainer.phase is Phase.RUNNING


def test_real_time_a_trial_starts_only_on_a_pose_newer_than_the_reset(tmp_path):
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    while not r.trials:
        r.step()
    assert s.trainer.phase is Phase.WAITING  # the reset has answered (the rig answers at once)
    assert s.tick(r.stamp) == STOP  # no new pose since the reset: the old one is pre-reset
    assert s.trainer.phase is Phase.WAITING
    r.pose()
    assert s.tick(r.stamp) != STOP and s.trainer.phase is Phase.RUNNING


def test_a_peg_trial_waits_for_a_wrench_before_it_starts(tmp_path):
    s = _peg_session(tmp_path, lockstep=False)
    s.activate()
    s.on_input("pose", "map", np.array([0.16, 0.01]), 1.0, 1.0)
    assert s.tick(1.0) == STOP and s.trainer.phase is Phase.WAITING
    s.on_input("wrench", "map", np.zeros(3), 1.0, 1.0)
    assert s.tick(1.0) != STOP and s.trainer.phase is Phase.RUNNING


def test_a_tick_without_a_new_pose_does_not_feed_the_move(tmp_path):
    """Real time: the move is judged on poses; a tick between two poses only checks the
    timeout (the move's window gets nothing)."""
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    r.pose()
    s.tick(r.stamp)  # trial 1 starts; its first move
    fed = []
    move = s.motion.move
    real = move.observe
    move.observe = lambda *a: fed.append(a) or real(*a)
    for _ in range(3):
        assert s.tick(r.stamp) not in (None, STOP)  # still moving, no pose
    assert fed == []
    r.pose()
    s.tick(r.stamp)
    assert len(fed) == 1


def test_refusals_are_counted_and_named_and_a_faulty_decision_keeps_the_outcome(tmp_path):
    r = Rig(tmp_path)
    s = r.session
    warns = []
    s.hooks.warn = warns.append
    s.activate()
    r.into_trial()
    real, calls = s.trainer.observe, []

    def refuse_twice_then_fail(obs, blocked=None):
        calls.append(blocked)
        if len(calls) <= 2:
            raise ValueError("state out of range")
        if len(calls) == 3:
            raise RuntimeError("planted")
        return real(obs, blocked)

    s.trainer.observe = refuse_twice_then_fail
    while len(calls) < 2:
        r.step()
    assert s.gate.rejected["learner"] == 2
    assert warns == ["state refused: state out of range"] * 2
    held = s.motion.held
    assert held is not None
    r.pose()
    with pytest.raises(RuntimeError):
        s.tick(r.stamp)
    assert s.motion.held == held  # the fault keeps the outcome for the next pose
    r.pose()
    s.tick(r.stamp)
    assert calls[3] == calls[0] and s.motion.held is None


def test_lock_step_never_counts_missed_ticks(tmp_path):
    """The loop statistics of a lock-step session follow the sim: however long the wall time
    between two periods, no tick is missed."""
    r = Rig(tmp_path, lockstep=True)
    wall = iter(range(0, 1000, 10))  # 10 s between any two readings
    r.session.stats.clock = lambda: float(next(wall))
    r.session.activate()
    for _ in range(3):
        r.pose()
    st = {x.name: x for x in r.session.statuses()}
    assert st["control loop"].values["missed_ticks"] == 0 and st["control loop"].level == OK


def test_the_reset_loops_recovery_reaches_the_sessions_info_log(tmp_path):
    r = Rig(tmp_path, reset="hang")  # the rig's info hook writes to r.logs
    r.session.activate()
    while not r.calls:
        r.step()
    r.calls[0].answer(False, "motor fault")
    r.session.trials.reset_answered(r.calls[0])
    r.wall.t += 60.0
    r.session.trials.poll_reset()
    r.calls[1].answer(True)
    r.session.trials.reset_answered(r.calls[1])
    assert "reset service /tdavq_sim/reset answered after 1 failed attempts" in r.logs


def test_the_silence_warning_names_every_silent_input(tmp_path):
    s = _peg_session(tmp_path, lockstep=False)
    warns = []
    s.hooks.warn = warns.append
    s.activate()
    s.on_input("pose", "map", np.array([0.16, 0.01]), 1.0, 1.0)
    s.on_input("wrench", "map", np.zeros(3), 1.0, 1.0)
    s.tick(1.0)  # trial 1 runs
    now = time.monotonic()
    s.wall = lambda: now + 5.0  # both inputs silent for 5 s
    assert s.check_silence() and s.silent == ["pose", "wrench"]
    assert warns == ["input silent for 1.0 s (pose, wrench): robot stopped, trial 1 aborted"]


def test_the_nodes_log_throttle_keys_on_the_kind_of_message_not_the_call_site():
    """One kind of message (differing only in its numbers) at most once per period; another
    kind is not held back by it (rclpy's throttle keys on the call site, and every message
    of the session goes through one: a reset's error hid a failed checkpoint's)."""
    from tdavq_ros.training.online_status import throttled

    got, now = [], [0.0]
    log = throttled(got.append, 5.0, clock=lambda: now[0])
    log("reset service /driver/home not available: waiting for it")
    log("checkpoint /run/ck.npz not written (trial 2): [Errno 17] File exists")
    log("checkpoint /run/ck.npz not written (trial 3): [Errno 17] File exists")  # same kind
    now[0] = 4.9
    log("checkpoint /run/ck.npz not written (trial 4): [Errno 17] File exists")
    now[0] = 5.0
    log("checkpoint /run/ck.npz not written (trial 5): [Errno 17] File exists")
    assert [m.split(":")[0] for m in got] == [
        "reset service /driver/home not available",
        "checkpoint /run/ck.npz not written (trial 2)",
        "checkpoint /run/ck.npz not written (trial 5)",
    ]


# -- a differential base, a scanner, the loop's missed ticks (robots users own) -----------------


def test_a_task_a_differential_base_cannot_drive_is_refused_naming_both(tmp_path):
    cfg = run_config.load("peg_in_hole")
    s = PlannerSettings(save_path=str(tmp_path / "peg.npz"), drive="differential")
    with pytest.raises(ValueError, match="drive: differential cannot drive task kind 'peg'"):
        OnlineSession(cfg, s, lockstep=False, call_reset=lambda: None,
                      cancel_reset=lambda f: None, background=False)  # fmt: skip


def wall_scan(distance: float) -> Scan:
    """A scan of a wall ``distance`` m ahead (east) of the scanner, nothing elsewhere."""
    angles = np.radians(np.arange(-180, 180))
    r = np.where(np.abs(angles) < 1.0, distance / np.cos(angles), np.inf)
    return Scan(-math.pi, math.radians(1), 0.05, 10.0, r)


def test_a_scanned_wall_ends_a_move_as_an_obstacle_the_learner_reads_as_a_bump(tmp_path):
    """With stop_distance, a move whose path the latest scan shows blocked ends before it moves
    (outcome obstacle) and the learner is told it was blocked; it decides again on the same
    observation. A scan older than input_timeout is not used; without stop_distance no scan
    is read (the contact rule: the move goes on)."""
    r = Rig(tmp_path, stop_distance=0.4, robot_radius=0.2, move_target="step")
    s = r.session
    assert s.scanning
    seen = []
    observe = s.trainer.observe
    s.trainer.observe = lambda obs, blocked: seen.append(blocked) or observe(obs, blocked)
    s.activate()
    r.into_trial()
    east = next(u for u, d in enumerate(s.task.directions) if d == (1.0, 0.0))
    s.on_input("range", "laser", wall_scan(0.3), r.stamp, r.stamp)
    m = s.motion
    d = m.move
    d.dx, d.dy, d.action = 1.0, 0.0, east  # the running move heads east, into the wall
    r.pose()
    n, k = len(seen), len(r.decisions)
    s.tick(r.stamp)
    assert m.counts["obstacle"] >= 1 and r.decisions[k].outcome == "obstacle"
    assert r.decisions[k].action == east
    assert seen[n] is True  # the learner read it as a bump
    # a stale scan: heard more than input_timeout (0.5 s of the rig's wall clock) ago
    r.wall.t += 0.6
    assert s.scan() is None
    (tmp_path / "plain").mkdir()
    plain = Rig(tmp_path / "plain")
    assert not plain.session.scanning
    plain.session.on_input("range", "laser", wall_scan(0.3), 2.0, 2.0)
    assert plain.session.scan() is None


def test_stop_distance_cannot_be_turned_on_at_run_time_without_a_scan_subscribed(tmp_path):
    r = Rig(tmp_path)
    assert "no scan is subscribed" in r.session.check("stop_distance", 0.3)
    assert r.session.check("stop_distance", 0.0) is None
    (tmp_path / "on").mkdir()
    on = Rig(tmp_path / "on", stop_distance=0.3)
    assert on.session.check("stop_distance", 0.5) is None
    on.session.apply("stop_distance", 0.5)
    assert on.session.motion.limits.stop_at == 0.5


# -- behaviours a real robot depends on, each with a test that fails when it breaks -------------


def test_a_move_that_times_out_is_told_to_the_learner_as_a_bump(tmp_path):
    """A base that creeps (0.03 m a period: too fast to stall, too slow to reach 0.45 m within
    step_timeout's 10 periods) times its moves out; each one is told to the learner as blocked,
    so it costs the bump penalty (-0.5) in the trial's return, while ~/decision says timeout
    (a timeout counted as a move that reached gave a return of 0)."""
    r = Rig(tmp_path, move_target="step")
    s = r.session
    told = []
    observe = s.trainer.observe
    s.trainer.observe = lambda obs, blocked=None: told.append(blocked) or observe(obs, blocked)

    def creep(v):
        if v != STOP and v is not None:
            d = np.array(v[:2]) / math.hypot(*v)
            r.pos = np.clip(r.pos + 0.03 * d, 0.25, 9.75)

    r.move = creep
    s.activate()
    while len(r.trials) < 2:
        r.step()
    outcomes = [d.outcome for d in r.decisions]
    assert outcomes and set(outcomes) == {"timeout"}, outcomes
    assert [b for b in told if b is not None][: len(outcomes)] == [True] * len(outcomes)
    t = r.trials[0]
    assert t.steps == 4 and t.ret == pytest.approx(4 * -0.5)


def test_a_new_run_over_an_old_checkpoint_leaves_a_consistent_pair_when_stopped_early(tmp_path):
    """An old run saved at trial 3 beside its 3-row log; a new run (resume off) over it, stopped
    before its first trial ends: it reported nothing saved (trial -1), and leaves its own
    checkpoint beside its own log (trial 1, aborted, one row), so a later resume carries on
    from there, not from the old run's trial 3 beside a log of the new run."""
    old = Rig(tmp_path)
    old.session.activate()
    while len(old.trials) < 3:
        old.step()
    old.session.finish()
    save = tmp_path / "run.npz"
    assert load(save).trial == 3 and len(read_metrics(tmp_path / "run.trials.csv")["trial"]) == 3
    new = Rig(tmp_path)  # resume off (the default)
    st = {x.name: x for x in new.session.statuses()}
    assert st["checkpoint"].values["saved_trial"] == -1  # nothing of this run saved yet
    new.session.activate()
    new.into_trial()  # trial 1 runs
    new.session.finish()
    log = read_metrics(tmp_path / "run.trials.csv")
    assert list(log["end"]) == ["aborted"] and load(save).trial == 1
    again = Rig(tmp_path, resume=True)
    assert again.session.agent.trial == 1


def test_an_online_session_keeps_a_bounded_window_of_trial_results(tmp_path, monkeypatch):
    """A node may run for days: past its window (here 10 trials) the trainer keeps between the
    last 10 and 20 results in memory, the newest last, and the trial log keeps every row."""
    from tdavq_ros.training import start

    monkeypatch.setattr(start, "ONLINE_RESULTS", 10)
    r = Rig(tmp_path)
    r.session.activate()
    sizes = []
    while len(r.trials) < 45:
        r.step()
        sizes.append(len(r.session.trainer.results))
    kept = r.session.trainer.results
    assert 10 <= len(kept) <= 20 and max(sizes) <= 20
    assert [x.trial for x in kept] == list(range(46 - len(kept), 46))
    assert len(read_metrics(tmp_path / "run.trials.csv")["trial"]) == 45


def test_the_learner_sees_the_lattice_point_a_move_ended_near_not_the_pose(tmp_path):
    """Lattice moves: a base that stopped 0.05 m short of its lattice point and 0.03 m to the
    side is, to the learner, on the point (the trial's lattice, anchored at its first pose);
    with lattice_state false, where it measured itself; a pose on the point is passed as it
    is (the ideal sim's numbers unchanged)."""
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    r.into_trial()
    ax, ay = s.lattice.nearest(*r.pos)
    seen = []
    observe = s.trainer.observe
    s.trainer.observe = lambda obs, blocked: (
        seen.append(obs["pose"].copy()) or observe(obs, blocked)
    )
    r.pose([ax + 0.45, ay + 0.03])
    s._decide("reached", r.stamp)
    assert seen[-1][:2] == pytest.approx([ax + 0.5, ay])
    s.apply("lattice_state", False)
    r.pose([ax + 0.45, ay + 0.03])
    s._decide("reached", r.stamp)
    assert seen[-1][:2] == pytest.approx([ax + 0.45, ay + 0.03])
    on = np.array([ax + 1.0, ay - 0.5])
    from tdavq_ros.training.online import snap

    assert snap(on, s.lattice) is on


def test_a_trial_that_starts_off_the_last_ones_lattice_moves_on_its_own(tmp_path):
    """A reset (a homing routine, a person) that puts the robot down off the first trial's
    lattice, at (2.1, 3.3) m: the new trial's lattice is anchored there. Its first state is
    that pose itself (not snapped to the old lattice), its moves' targets are its own lattice
    points, and the learner's states after them are too."""
    r = Rig(tmp_path)
    s = r.session
    seen = []
    observe = s.trainer.observe
    s.trainer.observe = lambda obs, blocked: (
        seen.append(obs["pose"].copy()) or observe(obs, blocked)
    )
    s.activate()
    while not r.trials:
        r.step()
    homed = np.array([2.1, 3.3])
    r.pos = homed.copy()
    answered = r.call

    def home():
        f = answered()
        r.pos = homed.copy()
        return f

    r.call = home
    n = len(seen)
    while len(r.trials) < 2:
        r.step()
    first = seen[n]
    assert first[:2] == pytest.approx(homed)  # the new trial's first state: where it was put
    assert s.lattice.nearest(*homed) == pytest.approx(homed)
    for p in seen[n + 1 :]:  # on the new lattice: (2.1 + 0.5 i, 3.3 + 0.5 j)
        assert np.allclose(np.remainder(p[:2] - homed + 0.25, 0.5), 0.25, atol=1e-9), p


def test_a_trial_that_starts_near_a_point_of_the_tasks_lattice_is_on_it_to_the_bit(tmp_path):
    """The task's lattice: its workspace's corner (0, 0), points half a step in, as the worlds
    and maps place them. A trial that starts 0.04 m and 0.03 m off its point (1.25, 1.25) m (a
    noisy start, within ANCHOR_TOL) moves on that lattice, not on one through its start: its
    first state is the point itself and its first move's target a point of the task's lattice,
    the very floats the world computes (so a policy trained headless is read at its states)."""
    r = Rig(tmp_path)
    s = r.session
    s.activate()
    r.pos = np.array([1.29, 1.22])
    r.pose()
    s.tick(r.stamp)
    assert s.trainer.phase is Phase.RUNNING
    assert s.lattice == s.home == (0.0, 0.0, 0.5)
    assert s.trainer.task._prev == (1.25, 1.25)  # the trial's first state
    points = {(0.5 * (i + 0.5), 0.5 * (j + 0.5)) for i, j in ((2, 3), (3, 2), (2, 1), (1, 2))}
    assert s.motion.move.target_xy in points


# -- a policy trained elsewhere, deployed: its budget, its exploration, evaluation ------------


def _trained(tmp_path, trials: int = 6):
    """A checkpoint trained for ``trials`` trials on the rig's box task."""
    (tmp_path / "train").mkdir()
    r = Rig(tmp_path / "train", save_every=1)
    r.session.activate()
    while len(r.trials) < trials:
        r.step()
    r.session.finish()
    return tmp_path / "train" / "run.npz"


def test_a_checkpoint_goes_on_learning_for_a_budget_counted_from_its_trial(tmp_path):
    """A policy trained for 6 trials, deployed with checkpoint and max_trials 4: trials 7 to
    10, then done, said in the log and in /diagnostics at WARN. Started with its whole budget
    spent (max_trials 0 is run.trials, 1000, counted from trial 6, so not spent), it learns on."""
    ck = _trained(tmp_path)
    (tmp_path / "deploy").mkdir()
    r = Rig(tmp_path / "deploy", checkpoint=str(ck), max_trials=4)
    s = r.session
    assert s.agent.trial == 6 and s.trainer.budget == 10 and s.trainer.start_trial == 6
    s.activate()
    for _ in range(400):
        r.step()
    assert [t.trial for t in r.trials] == [7, 8, 9, 10] and s.trainer.phase is Phase.DONE
    st = next(x for x in s.statuses() if x.name == "learner")
    assert st.level == WARN and "budget (4 trials) is spent" in st.message
    assert any("done after 10 trials" in m for m in r.logs)
    # a run whose budget is done when it starts says so at activation, never silent
    (tmp_path / "again").mkdir()
    r2 = Rig(tmp_path / "again", checkpoint=str(tmp_path / "deploy" / "run.npz"), max_trials=4)
    r2.session.trainer.set_budget(r2.session.trainer.start_trial)  # a spent budget
    r2.session.activate()
    assert any("nothing to do" in m and "robot stands" in m for m in r2.logs)
    (tmp_path / "on").mkdir()
    r3 = Rig(tmp_path / "on", checkpoint=str(ck))  # max_trials 0: run.trials (1000) more
    assert r3.session.trainer.budget == 6 + 1000


def test_a_checkpoint_brings_its_own_learner_settings_and_the_log_names_those_that_differ(
    tmp_path,
):
    """A checkpoint trained with chi 0.7, deployed over the box task file's chi 0.4: the
    learner keeps 0.7 and the log says the checkpoint's settings apply, naming chi with both
    values; one trained with the task file's settings says they are the same."""
    ck = _trained(tmp_path)
    a = load(ck)
    a.config = a.config.replace(chi=0.7)
    save(a, tmp_path / "other.npz")
    (tmp_path / "deploy").mkdir()
    r = Rig(tmp_path / "deploy", checkpoint=str(tmp_path / "other.npz"))
    assert r.session.agent.config.chi == 0.7
    said = next(m for m in r.logs if "starting from" in m)
    assert "the checkpoint's learner settings apply" in said
    assert "chi 0.7 (task file 0.4)" in said and "delta" not in said
    (tmp_path / "same").mkdir()
    same = Rig(tmp_path / "same", checkpoint=str(ck))
    assert any("starting from" in m and "(the same)" in m for m in same.logs)


def test_a_resumed_deployment_keeps_its_budget_from_where_it_began(tmp_path):
    """Deployed from trial 6 for 4 trials, killed after 2 (resume): it goes on to trial 10."""
    ck = _trained(tmp_path)
    (tmp_path / "deploy").mkdir()
    r = Rig(tmp_path / "deploy", checkpoint=str(ck), max_trials=4, save_every=1)
    r.session.activate()
    while len(r.trials) < 2:
        r.step()
    r.session.finish()
    back = Rig(tmp_path / "deploy", checkpoint=str(ck), max_trials=4, resume=True)
    assert back.session.agent.trial == 8 and back.session.trainer.start_trial == 6
    assert back.session.trainer.budget == 10


def test_epsilon_for_fine_tuning_and_evaluation_that_learns_nothing(tmp_path):
    """epsilon 0.3: constant whatever the learner's schedule; evaluate: epsilon 0, greedy, and
    after 5 trials the codebook and Q are what the checkpoint held (no TD update, no new
    cell, no merge), the trials logged."""
    ck = _trained(tmp_path)
    (tmp_path / "tune").mkdir()
    tune = Rig(tmp_path / "tune", checkpoint=str(ck), epsilon=0.3)
    a = tune.session.agent
    assert a.epsilon == 0.3 and a.config.epsilon(10**6) == 0.3 and not a.frozen
    tune.session.apply("learner.alpha", 0.1)  # another learner change keeps this run's epsilon
    assert a.epsilon == 0.3
    (tmp_path / "eval").mkdir()
    ev = Rig(tmp_path / "eval", checkpoint=str(ck), evaluate=True, max_trials=5)
    a = ev.session.agent
    a._q[: a.n_cells] = np.random.default_rng(0).normal(0.0, 1.0, a.q.shape)  # TD errors != 0
    cw, q = a.codewords.copy(), a.q.copy()
    assert a.frozen and a.epsilon == 0.0 and ev.session.trainer.merge_every == 0
    ev.session.activate()
    ev.into_trial()
    assert "evaluating (nothing learnt)" in next(
        x for x in ev.session.statuses() if x.name == "learner").message  # fmt: skip
    for _ in range(400):
        ev.step()
    assert len(ev.trials) == 5
    assert np.array_equal(a.codewords, cw) and np.array_equal(a.q, q)


def test_a_pose_in_flight_when_the_reset_answers_does_not_start_the_next_trial(tmp_path):
    """The reset takes 0.3 s; the last pose before the call was stamped s. A pose stamped s +
    0.1 s that arrives after the answer (in flight, a sensor queue behind the service) is the
    last trial's end, not the new start: the trial starts on the first pose stamped after s +
    0.3 s, where the reset put the robot (the free-running sim at 20x started a trial from such
    a pose, in the goal room, and the learner never recovered)."""
    r = Rig(tmp_path, reset="wait")
    s = r.session
    s.activate()
    while not r.calls:
        r.step()
    f, old, s0 = r.calls[-1], r.pos.copy(), r.stamp
    r.wall.t += 0.3  # the reset takes 0.3 s
    f.answer(True)
    s.trials.reset_answered(f)
    assert s.trainer.phase is Phase.WAITING
    s.on_input("pose", "map", old, s0 + 0.1, s0 + 0.31)
    s.tick(s0 + 0.31)
    assert s.trainer.phase is Phase.WAITING  # not started on the stale pose
    new = np.array([6.25, 3.75])
    s.on_input("pose", "map", new, s0 + 0.32, s0 + 0.32)
    s.tick(s0 + 0.32)
    assert s.trainer.phase is Phase.RUNNING
    assert s.lattice.nearest(*new) == pytest.approx(tuple(new))
    assert s.trainer.task._prev == pytest.approx(tuple(new))  # the trial's first pose
