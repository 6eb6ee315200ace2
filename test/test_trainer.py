"""The ROS-free Trainer: its state machine, merges, budget, log, autosave and resume (no rclpy)."""

from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tdavq_ros import fast
from tdavq_ros.core import TDAVQ, LearnerConfig, load, read_extra
from tdavq_ros.core import checkpoint as ck
from tdavq_ros.training import run_config
from tdavq_ros.training.autosave import Autosaver
from tdavq_ros.training.runner import train
from tdavq_ros.training.tasks import Task, TaskParams
from tdavq_ros.training.trainer import Phase, Trainer
from tdavq_ros.training.trial_log import TrialLog, read_metrics

BIN = Path(sys.executable).parent
BOX = TaskParams(kind="maze", unit=1.0, step=1.0, goal=(8.0, 8.0, 10.0, 10.0))


def pose(x: float, y: float) -> dict[str, np.ndarray]:
    return {"pose": np.array([x, y])}


def agent(**kw) -> TDAVQ:
    cfg = LearnerConfig(**{"dim": 2, "n_actions": 4, "chi": 0.4, "delta": 1.5, **kw})
    return TDAVQ(cfg, seed=0)


def test_phases_step_limit_goal_reset_and_budget():
    a, task = agent(), Task(BOX)
    tr = Trainer(a, task, max_steps=3, budget=2)
    assert tr.phase is Phase.WAITING
    assert 0 <= tr.observe(pose(0.5, 0.5)) < 4 and tr.phase is Phase.RUNNING
    assert tr.observe(pose(1.5, 0.5)) >= 0
    assert tr.observe(pose(2.5, 0.5)) >= 0
    assert tr.observe(pose(3.5, 0.5)) == -1  # third step: the step limit
    assert tr.phase is Phase.RESETTING and tr.results[-1].end == "limit"
    assert (tr.results[-1].trial, tr.results[-1].steps, tr.results[-1].success) == (1, 3, False)
    assert tr.observe(pose(0.5, 0.5)) == -1  # resetting: stop, nothing learnt
    assert a.total_steps == 3
    tr.world_reset()
    tr.observe(pose(7.5, 8.5))
    assert tr.observe(pose(8.5, 8.5)) == -1  # in the goal region
    r = tr.results[-1]
    assert (r.trial, r.steps, r.success, r.end, r.ret) == (2, 1, True, "goal", 1.0)
    assert tr.phase is Phase.DONE and tr.observe(pose(0.5, 0.5)) == -1


def test_the_trainer_is_the_loop_of_fig3():
    """train() through the Trainer gives exactly what a plain loop over the core gives."""
    base = run_config.load("open_maze")  # rho 0.3: merges at most of the 7-trial marks
    cfg = base.replace(merge_every=7, learner=dataclasses.replace(base.learner, rho=0.3))
    got, res = train(cfg, seed=4, trials=40)
    ref = cfg.make_agent(4)
    world, task = cfg.make_world(), cfg.make_task()
    steps, merged = [], []
    try:
        for i in range(40):
            obs, _ = world.reset(seed=4 if i == 0 else None)
            u = ref.start_trial(task.reset(obs))
            n = 0
            while n < cfg.max_steps:
                x, g, done, bumped = task.step(world.step(u)[0])
                u = ref.step(g, x, done, bumped)
                n += 1
                if done:
                    break
            ref.end_trial()
            if ref.trial % 7 == 0:
                before, after = ref.merge()
                merged.append(before - after)
            else:
                merged.append(0)
            steps.append(n)
    finally:
        world.close()
    assert [r.steps for r in res] == steps
    np.testing.assert_array_equal(got.codewords, ref.codewords)
    np.testing.assert_array_equal(got.q, ref.q)
    assert sum(merged) > 0  # the run merges, so the cadence below is checked
    assert [r.merged for r in res] == merged and got.merges == ref.merges


def mergeable() -> TDAVQ:
    """Two pairs of neighbouring codewords with identical profiles: a merge halves them."""
    cw = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [11.0, 0.0]])
    q = np.array([[0.1] * 4, [0.1] * 4, [-0.2] * 4, [-0.2] * 4])
    return TDAVQ.from_arrays(LearnerConfig(dim=2, n_actions=4, rho=0.01, chi=100.0), cw, q, seed=0)


def test_merge_requested_in_a_trial_waits_for_its_end():
    a = mergeable()
    tr = Trainer(a, Task(BOX), max_steps=2)
    tr.observe(pose(0.2, 0.2))
    got = []
    assert tr.request_merge(lambda b, c: got.append((b, c))) is False
    assert got == [] and a.n_cells == 4
    tr.observe(pose(0.2, 1.2))
    tr.observe(pose(0.2, 2.2))  # the step limit ends the trial: the merge happens now
    assert got == [(4, 2)] and a.n_cells == 2 and tr.results[-1].merged == 2
    assert tr.request_merge(lambda b, c: got.append((b, c))) is True  # between trials: now
    assert got[-1] == (2, 2)


def test_merge_schedule_every_n_trials():
    a = mergeable()
    tr = Trainer(a, Task(BOX), max_steps=1, merge_every=2)
    for k in range(1, 5):
        tr.observe(pose(5.0, 5.0))
        tr.observe(pose(5.0, 6.0))
        tr.world_reset()
        assert a.n_cells == (4 if k < 2 else 2), k
    assert [r.merged for r in tr.results] == [0, 2, 0, 0]


def test_abort_ends_the_trial_without_learning():
    a, task = agent(), Task(BOX)
    tr = Trainer(a, task, max_steps=100)
    tr.observe(pose(0.5, 0.5))
    tr.observe(pose(0.5, 0.5))  # a bump: self_td changes Q
    q = a.q.copy()
    assert tr.abort_trial() is True
    np.testing.assert_array_equal(a.q, q)
    r = tr.results[-1]
    assert (r.end, r.success, r.trial, a.trial) == ("aborted", False, 1, 1)
    assert tr.phase is Phase.RESETTING and tr.abort_trial() is False


def test_an_online_trainer_keeps_a_bounded_window_of_results():
    """keep_results k: after every trial ``results`` ends with the latest trials in order and
    holds between k and 2k of them (None keeps all, as a headless run returns them); an
    online run keeps at least the 100 its status and progress read."""
    from tdavq_ros.training.start import ONLINE_RESULTS

    a, task = agent(), Task(BOX)
    tr = Trainer(a, task, max_steps=1, keep_results=3)
    for n in range(1, 21):
        tr.observe(pose(0.5, 0.5))
        tr.observe(pose(1.5, 0.5))  # the step limit: the trial ends
        tr.world_reset()
        got = [r.trial for r in tr.results]
        assert got == list(range(n - len(got) + 1, n + 1)), (n, got)
        assert min(n, 3) <= len(got) <= 6, (n, got)
    every = Trainer(agent(), task, max_steps=1)
    for _ in range(20):
        every.observe(pose(0.5, 0.5))
        every.observe(pose(1.5, 0.5))
        every.world_reset()
    assert [r.trial for r in every.results] == list(range(1, 21))
    with pytest.raises(ValueError, match="keep_results must be >= 1 or None, got 0"):
        Trainer(agent(), task, max_steps=1, keep_results=0)
    assert ONLINE_RESULTS >= 100


def test_finish_trial_ends_a_trial_someone_else_stepped_as_observe_would():
    """The compiled path steps a trial itself and hands its end back: the same result row as
    observe's ending (success from the end, the return given); refused, naming the call, with
    no running trial or an end that is not goal or limit."""
    a, task = agent(), Task(BOX)
    tr = Trainer(a, task, max_steps=100, budget=3)
    tr.observe(pose(0.5, 0.5))
    tr.observe(pose(1.5, 0.5))  # one learner step, as the kernel would have taken
    with pytest.raises(RuntimeError) as e:
        tr.finish_trial("aborted", 0.0)
    assert str(e.value) == (
        "finish_trial('aborted') needs a running trial and an end of 'goal' or 'limit' "
        "(phase: RUNNING)"
    )
    assert tr.phase is Phase.RUNNING and tr.results == []  # nothing ended
    tr.finish_trial("goal", 2.5)
    r = tr.results[-1]
    assert (r.trial, r.steps, r.success, r.end, r.ret) == (1, 1, True, "goal", 2.5)
    assert tr.phase is Phase.RESETTING and a.trial == 1
    with pytest.raises(RuntimeError, match=r"finish_trial\('limit'\) .*\(phase: RESETTING\)"):
        tr.finish_trial("limit", 0.0)
    tr.world_reset()
    tr.observe(pose(0.5, 0.5))
    tr.finish_trial("limit", -1.0)
    r = tr.results[-1]
    assert (r.trial, r.steps, r.success, r.end, r.ret) == (2, 0, False, "limit", -1.0)


@pytest.mark.parametrize("task, stop", [("open_maze", 13), ("open_maze", 1), ("peg_in_hole", 9)])
def test_resume_at_a_trial_boundary_ends_bit_identical(tmp_path, task, stop):
    """Stopped after ``stop`` trials and resumed from its checkpoint, a run ends exactly as one
    that never stopped: learner, RNGs (learner's and world's), merges and the trial log."""
    cfg = run_config.load(task).replace(merge_every=5)
    n = 20
    whole, _ = train(cfg, seed=2, trials=n, out=tmp_path / "whole", save_every=1)
    part = tmp_path / "part"
    train(cfg, seed=2, trials=stop, out=part, save_every=1)
    resumed, _ = train(cfg, seed=2, trials=n - stop, out=part, resume=part / "checkpoint.npz")
    np.testing.assert_array_equal(resumed.codewords, whole.codewords)
    np.testing.assert_array_equal(resumed.q, whole.q)
    np.testing.assert_array_equal(resumed.eligibility, whole.eligibility)
    assert resumed.rng.bit_generator.state == whole.rng.bit_generator.state
    assert (resumed.trial, resumed.total_steps, resumed.merges) == (
        n,
        whole.total_steps,
        whole.merges,
    )
    assert (part / "metrics.csv").read_text() == (tmp_path / "whole" / "metrics.csv").read_text()


def test_log_is_cut_back_to_the_checkpoint_and_a_torn_line_dropped(tmp_path):
    p = tmp_path / "log.csv"
    log = TrialLog(p)
    from tdavq_ros.training.trial_log import TrialResult

    for k in range(1, 6):
        log.append(TrialResult(k, 10 * k, 0.0, False, 3, 0.5, 0, "limit"))
    log.close()
    with open(p, "a") as f:
        f.write("6,60,0.0")  # killed mid-write
    log = TrialLog(p, keep=3)
    log.close()
    m = read_metrics(p)
    assert m["trial"].tolist() == [1, 2, 3] and m["steps"].tolist() == [10, 20, 30]
    assert list(m["end"]) == ["limit"] * 3


def test_a_save_that_fails_halfway_leaves_the_previous_checkpoint(tmp_path, monkeypatch):
    a = mergeable()
    path = tmp_path / "ck.npz"
    saver = Autosaver(path)
    saver.save(a)
    before = path.read_bytes()
    a.merge()

    def torn(f, **arrays):  # writes part of a file, then the disk is full
        f.write(b"PK\x03\x04 half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ck.np, "savez", torn)
    errors = []
    saver.on_error = errors.append
    saver.save(a)
    assert saver.failures == 1 and "No space left" in saver.last_error and errors
    assert path.read_bytes() == before and load(path).n_cells == 4
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file is gone
    monkeypatch.undo()
    saver.save(a)  # the next save works again and clears the error
    assert saver.last_error == "" and load(path).n_cells == 2


def test_an_unwritable_checkpoint_never_stops_training(tmp_path):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where a folder should be")
    cfg = run_config.load("open_maze")
    a = cfg.make_agent(0)
    saver = Autosaver(blocker / "ck.npz", background=True)
    tr = Trainer(a, cfg.make_task(), max_steps=5, saver=saver, save_every=1)
    world = cfg.make_world()
    try:
        for _ in range(3):
            obs, _ = world.reset(seed=0)
            tr.world_reset()
            u = tr.observe(obs)
            while tr.phase is Phase.RUNNING:
                u = tr.observe(world.step(u)[0])
    finally:
        world.close()
    saver.flush()
    # the writer coalesces snapshots taken faster than it writes: at least one failed write
    assert a.trial == 3 and saver.failures >= 1 and saver.saved_trial == -1
    assert "not_a_folder" in saver.last_error or "Not a directory" in saver.last_error
    tr.close()


def test_train_killed_with_sigkill_resumes_losing_at_most_the_running_trial(tmp_path):
    """`tdavq train` killed at a random moment; `--resume` continues the trial numbers."""
    out = tmp_path / "run"
    cmd = [str(BIN / "tdavq"), "train", "critical_maze", "--trials", "400", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    metrics = out / "metrics.csv"
    end = time.monotonic() + 60
    while time.monotonic() < end and (
        not metrics.exists() or len(read_metrics(metrics)["trial"]) < 30
    ):
        time.sleep(0.05)
    p.kill()  # SIGKILL
    p.wait(10)
    logged = read_metrics(metrics)["trial"].tolist()
    saved = load(out / "checkpoint.npz").trial
    assert len(logged) >= 30 and logged == list(range(1, len(logged) + 1))
    assert saved >= logged[-1] - 1  # the last finished trial may still be in its write
    r = subprocess.run(
        [*cmd, "--resume", str(out / "checkpoint.npz"), "--trials", str(saved + 5)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    after = read_metrics(metrics)["trial"].tolist()
    assert after == list(range(1, saved + 6))  # contiguous, no trial twice
    assert load(out / "checkpoint.npz").trial == saved + 5
    with open(metrics, newline="") as f:
        assert next(csv.reader(f))[-1] == "end"


needs_numba = pytest.mark.skipif(not fast.available(), reason="the [fast] extra is absent")

KILL_CHILD = r"""
import os, sys
import numpy as np
from tdavq_ros.core import checkpoint as ck
from tdavq_ros.training import run_config, trial_log
from tdavq_ros.training.runner import train

task, out, n, point, at = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5])
cfg = run_config.load(task).replace(merge_every=4)
world = cfg.make_world()
if point == "mid_trial":  # the 5th world step of trial `at`
    step, reset, count = world.step, world.reset, [0, 0]
    def counting_reset(*a, **k):
        count[:] = [count[0] + 1, 0]
        return reset(*a, **k)
    def killing_step(u):
        count[1] += 1
        if count == [at, 5]:
            os._exit(9)
        return step(u)
    world.step, world.reset = killing_step, counting_reset
elif point == "mid_fast_trial":  # trial `at` stepped by the compiled kernel, not yet ended
    from tdavq_ros.training.trainer import Trainer
    finish = Trainer.finish_trial
    def killing_finish(self, end, ret):
        if self.agent.trial + 1 == at:
            os._exit(9)
        finish(self, end, ret)
    Trainer.finish_trial = killing_finish
elif point == "after_log_row":  # trial `at` is in the log, not yet in a checkpoint
    append = trial_log.TrialLog.append
    def killing_append(self, r):
        append(self, r)
        if r.trial == at:
            os._exit(9)
    trial_log.TrialLog.append = killing_append
elif point in ("mid_checkpoint", "after_checkpoint"):
    savez, replace, writes = np.savez, os.replace, [0]
    def torn(f, **arrays):
        writes[0] += 1
        if writes[0] == at and point == "mid_checkpoint":
            f.write(b"PK\x03\x04 half")
            f.flush()
            os._exit(9)
        savez(f, **arrays)
    def replaced(a, b):
        replace(a, b)
        if writes[0] == at and point == "after_checkpoint":
            os._exit(9)
    ck.np.savez, ck.os.replace = torn, replaced
train(cfg, seed=3, trials=n, out=out, world=world, save_every=3, use_fast=point != "mid_trial")
world.close()
"""


@pytest.mark.parametrize(
    "point, at",
    [
        ("mid_trial", 8),
        pytest.param("mid_fast_trial", 8, marks=needs_numba),
        ("after_log_row", 7),
        ("mid_checkpoint", 3),
        ("after_checkpoint", 2),
    ],
)
def test_killed_at_each_point_the_log_matches_the_checkpoint_and_resuming_ends_as_one_run(
    tmp_path, point, at
):
    """A run killed (os._exit: no finally, no flush) in a trial, between a trial's log row
    and its checkpoint, inside a checkpoint write, and just after one: the checkpoint left is
    whole and names a trial whose row is in the log; resumed from it, the log is cut back to
    that trial and the run ends with the codebook, Q, RNG and log of a run never killed."""
    task, n = "open_maze", 16
    cfg = run_config.load(task).replace(merge_every=4)
    whole, _ = train(cfg, seed=3, trials=n, out=tmp_path / "whole", save_every=3)
    part = tmp_path / "part"
    child = subprocess.run(
        [sys.executable, "-c", KILL_CHILD, task, str(part), str(n), point, str(at)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert child.returncode == 9, child.stderr
    saved = load(part / "checkpoint.npz")
    logged = read_metrics(part / "metrics.csv")["trial"].tolist()
    # saves at trials 3, 6, 9, ...: the checkpoint is the last whole one before the kill
    want_saved = {"mid_trial": 6, "mid_fast_trial": 6, "after_log_row": 6,
                  "mid_checkpoint": 3 * (at - 1), "after_checkpoint": 3 * at}[point]  # fmt: skip
    assert saved.trial == want_saved, (point, saved.trial)
    assert saved.trial % 3 == 0 and logged[: saved.trial] == list(range(1, saved.trial + 1))
    assert len(logged) >= saved.trial  # the log may run ahead of the checkpoint, never behind
    assert not [f for f in part.iterdir() if f.name.endswith(".tmp")] or point == "mid_checkpoint"
    resumed, _ = train(cfg, seed=3, trials=n - saved.trial, out=part, save_every=3,
                       resume=part / "checkpoint.npz")  # fmt: skip
    np.testing.assert_array_equal(resumed.codewords, whole.codewords)
    np.testing.assert_array_equal(resumed.q, whole.q)
    assert resumed.rng.bit_generator.state == whole.rng.bit_generator.state
    assert (part / "metrics.csv").read_text() == (tmp_path / "whole" / "metrics.csv").read_text()


def test_a_new_budget_applies_between_trials_and_waits_for_a_running_one():
    """set_budget: a done run with budget left goes on (through a reset), a run between
    trials that is now past its budget is done, and a running trial is never cut: the new
    budget acts at its end."""
    a, task = agent(), Task(BOX)
    tr = Trainer(a, task, max_steps=2, budget=1)
    tr.observe(pose(0.5, 0.5))
    tr.observe(pose(1.5, 0.5))
    assert tr.observe(pose(2.5, 0.5)) == -1 and tr.phase is Phase.DONE and a.trial == 1
    tr.set_budget(1)  # not more than done: stays done
    assert tr.phase is Phase.DONE
    tr.set_budget(3)
    assert tr.phase is Phase.RESETTING
    tr.set_budget(1)  # between trials and past it again: done
    assert tr.phase is Phase.DONE
    tr.set_budget(None)  # no limit
    assert tr.phase is Phase.RESETTING
    tr.world_reset()
    assert tr.phase is Phase.WAITING
    tr.set_budget(1)  # waiting for the first observation, and past it: done
    assert tr.phase is Phase.DONE
    tr.set_budget(None)
    tr.world_reset()
    tr.set_budget(2)  # waiting, one trial left: still waiting
    assert tr.phase is Phase.WAITING
    tr.observe(pose(0.5, 0.5))
    assert tr.phase is Phase.RUNNING
    tr.set_budget(0)  # inside a trial: it runs to its end, then the run is done
    assert tr.phase is Phase.RUNNING
    tr.observe(pose(1.5, 0.5))
    tr.observe(pose(2.5, 0.5))
    assert tr.phase is Phase.DONE and a.trial == 2


@pytest.fixture(scope="module")
def ten_in_one_go(tmp_path_factory):
    """The reference for the two stop-and-resume tests below: open maze, seed 5, ten trials,
    a save every five, never stopped. (q, metrics.csv text)."""
    out = tmp_path_factory.mktemp("whole")
    whole, _ = train(run_config.load("open_maze"), seed=5, trials=10, out=out, save_every=5)
    return whole.q, (out / "metrics.csv").read_text()


def test_a_run_stopped_between_save_points_keeps_its_last_trial_and_world_stream(
    tmp_path, ten_in_one_go
):
    """Seven trials with a save every five: the checkpoint at the end is trial 7 (written by
    the closing save, with the world's random stream), and resuming it for three more ends as
    ten trials in one go."""
    cfg = run_config.load("open_maze")
    whole_q, whole_log = ten_in_one_go
    part = tmp_path / "part"
    train(cfg, seed=5, trials=7, out=part, save_every=5)
    assert load(part / "checkpoint.npz").trial == 7
    extra = read_extra(part / "checkpoint.npz")
    assert extra["seed"] == 5 and extra["world_rng"]["bit_generator"] == "PCG64"
    resumed, _ = train(cfg, seed=5, trials=3, out=part, save_every=5,
                       resume=part / "checkpoint.npz")  # fmt: skip
    np.testing.assert_array_equal(resumed.q, whole_q)
    assert (part / "metrics.csv").read_text() == whole_log


def test_ctrl_c_between_trials_saves_the_finished_trials_with_the_world_stream(
    tmp_path, ten_in_one_go
):
    """A KeyboardInterrupt as the 8th trial's world reset begins (save every 5): the closing
    save writes trial 7 with the world's random stream and the log's row count, and resuming
    it ends as ten trials in one go."""
    cfg = run_config.load("open_maze")
    whole_q, whole_log = ten_in_one_go
    world, resets = cfg.make_world(), [0]
    reset = world.reset

    def interrupted_reset(*a, **k):
        resets[0] += 1
        if resets[0] == 8:
            raise KeyboardInterrupt
        return reset(*a, **k)

    world.reset = interrupted_reset
    part = tmp_path / "part"
    with pytest.raises(KeyboardInterrupt):
        train(cfg, seed=5, trials=10, out=part, save_every=5, world=world)
    world.close()
    extra = read_extra(part / "checkpoint.npz")
    assert load(part / "checkpoint.npz").trial == 7 and extra["log_rows"] == 7
    assert extra["seed"] == 5 and extra["world_rng"]["bit_generator"] == "PCG64"
    resumed, _ = train(cfg, seed=5, trials=3, out=part, save_every=5,
                       resume=part / "checkpoint.npz")  # fmt: skip
    np.testing.assert_array_equal(resumed.q, whole_q)
    assert (part / "metrics.csv").read_text() == whole_log


def test_the_background_writer_keeps_the_newest_snapshot_and_flush_waits_for_it(tmp_path):
    """A writer held at its gate: flush times out (False) while a write is stuck, returns True
    once it is done; snapshots taken meanwhile are coalesced to the newest; close ends the
    thread; a foreground saver has nothing to wait for."""
    import threading

    gate, started = threading.Event(), threading.Event()

    def held():
        started.set()
        assert gate.wait(10.0)

    a = mergeable()
    saver = Autosaver(tmp_path / "ck.npz", background=True, before_write=held)
    saver.save(a)
    assert started.wait(10.0) and saver.busy
    t0 = time.monotonic()
    assert saver.flush(timeout=0.2) is False  # stuck in its write: not done in time
    assert 0.2 <= time.monotonic() - t0 < 5.0  # and it did wait, about the timeout
    a.trial = 7
    saver.save(a)  # two more snapshots while the first is being written: the newest wins
    a.trial = 9
    saver.save(a)
    threading.Timer(0.1, gate.set).start()
    assert saver.flush(timeout=10.0) is True and not saver.busy
    assert saver.written == 2 and load(tmp_path / "ck.npz").trial == 9  # the first and the newest
    thread = saver._thread
    saver.close()
    assert saver._thread is None and not thread.is_alive()
    assert Autosaver(tmp_path / "fg.npz").flush(timeout=0.0) is True


def test_a_trials_row_has_its_return_cells_and_the_epsilon_it_ran_with():
    """Linear epsilon 1.0 -> 0.0 over 4 trials: trial k (1-based) ran with 1 - (k - 1) / 4.
    The return sums the rewards (a move the caller says was blocked is a bump even though
    the pose moved a full step); cells are the learner's count after the trial."""
    a = agent(epsilon_start=1.0, epsilon_end=0.0, epsilon_decay_trials=4,
              epsilon_schedule="linear")  # fmt: skip
    tr = Trainer(a, Task(BOX), max_steps=3)
    for k in range(1, 4):
        tr.observe(pose(0.5, 0.5))
        tr.observe(pose(1.5, 0.5), blocked=True)  # moved a step, yet blocked: -0.5
        tr.observe(pose(1.5, 0.5))  # did not move: a bump, -0.5
        tr.observe(pose(2.5, 0.5), blocked=False)  # the step limit
        r = tr.results[-1]
        assert (r.trial, r.steps, r.ret, r.cells) == (k, 3, -1.0, a.n_cells)
        assert r.epsilon == pytest.approx(1.0 - (k - 1) / 4)
        tr.world_reset()


def test_a_trainer_whose_budget_is_already_used_up_starts_done():
    a = agent()
    a.trial = 5  # a resumed learner that has run 5 trials
    assert Trainer(a, Task(BOX), max_steps=3, budget=5).phase is Phase.DONE
    assert Trainer(a, Task(BOX), max_steps=3, budget=6).phase is Phase.WAITING
