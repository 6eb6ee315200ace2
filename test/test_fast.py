"""The compiled fast path (tdavq_ros.fast) gives the reference path's numbers, bit for bit.

Each comparison trains the same configuration and seed twice, once stepping world.step,
task.step and learner.step in Python (use_fast=False) and once in the numba kernel, and then
compares everything a run leaves behind: the trial log, Q, the codewords, visits, traces, every
counter and both random streams. The expected values are the reference path's own outputs: an
independent computation of the same thing, since the kernel shares no code with it.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdavq_ros import fast
from tdavq_ros.core.config import CHOICES
from tdavq_ros.experiments.paper import EXPERIMENTS
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import train

numba = pytest.importorskip("numba", reason="the [fast] extra is not installed")

MAZE_VARIANTS = [
    (name, i)
    for name, exp in EXPERIMENTS.items()
    for i, v in enumerate(exp.variants)
    if run_config.load(v.task).task.kind == "maze"
]


def assert_same_run(a, b):
    (res_a, st_a), (res_b, st_b) = a, b
    assert len(res_a) == len(res_b)
    for ra, rb in zip(res_a, res_b):
        assert ra == rb, (ra, rb)
    assert st_a.keys() == st_b.keys()
    for k in st_a:
        va, vb = st_a[k], st_b[k]
        if isinstance(va, np.ndarray):
            assert va.shape == vb.shape and np.array_equal(va, vb), k
        else:
            assert va == vb, k


def run(cfg, seed, trials, use_fast, **kw):
    world = cfg.make_world()
    try:
        agent, res = train(cfg, seed=seed, trials=trials, world=world, use_fast=use_fast, **kw)
        return res, fast.run_state(agent, world)
    finally:
        world.close()


def both(cfg, seed, trials, **kw):
    """The run on the reference path, then on the fast path, which must have taken every step
    (the kernel's own count of the steps it ran)."""
    ref = run(cfg, seed, trials, False, **kw)
    taken = []
    real = fast.FastMaze.run_trial

    def counted(self, trainer, info):
        before = self.steps
        ok = real(self, trainer, info)
        taken.append(self.steps - before if ok else 0)
        return ok

    fast.FastMaze.run_trial = counted
    try:
        fst = run(cfg, seed, trials, True, **kw)
    finally:
        fast.FastMaze.run_trial = real
    assert taken == [r.steps for r in fst[0]], "some trials ran on the reference path"
    return ref, fst


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize(("exp", "vi"), MAZE_VARIANTS)
def test_every_maze_experiment_runs_the_same_on_both_paths(exp, vi, seed):
    """Each maze variant of the reproduction at its quick settings, two seeds: the trial log and
    the learner agree exactly; and the fast path really ran (its step count)."""
    cfg = EXPERIMENTS[exp].variants[vi].config(True)
    trials = min(cfg.trials, 60)
    cfg = cfg.replace(merge_every=min(cfg.merge_every, 20) if cfg.merge_every else 0)
    ref, fst = both(cfg, seed, trials)
    assert_same_run(ref, fst)
    assert sum(r.steps for r in ref[0]) > 1000  # a run long enough to mean something
    if EXPERIMENTS[exp].variants[vi].name == "merge":  # codebooks merged between fast trials
        assert any(r.merged for r in ref[0])


def _small(**learner):
    cfg = run_config.load("critical_maze").replace(max_steps=400, merge_every=5)
    return cfg.with_learner(epsilon_decay_trials=25, **learner)


STEP_NAMES = "chi_test td_reward terminal_rule delta_test bump_rule new_q tie_break chi_signal"
STEP_OPTIONS = [
    (name, value)
    for name in (STEP_NAMES + " exploration persistence trace_reset").split()
    for value in CHOICES[name]
]


@pytest.mark.parametrize(("name", "value"), STEP_OPTIONS)
def test_every_reading_of_fig3_runs_the_same_on_both_paths(name, value):
    """Every value of every option the kernel branches on (chi 0.2 so appends happen often,
    merges every 5 trials), one short run each."""
    cfg = _small(chi=0.2, **{name: value})
    assert_same_run(*both(cfg, 3, 30))


def test_ez_greedy_with_a_short_cap_runs_the_same_on_both_paths():
    """A heavy-tailed repeat length (mu 1.2) capped at 3 steps: the cap bites often."""
    cfg = _small(chi=0.2, exploration="ez", ez_mu=1.2, ez_max=3)
    assert_same_run(*both(cfg, 6, 30))


def test_the_grid_control_and_faithful_reading_agree_and_the_kernel_took_the_steps():
    cfg = _small(chi=0.2).replace(learner_kind="grid")
    world = cfg.make_world()
    try:
        agent = cfg.make_agent(5)
        path = fast.maze_path(world, cfg.make_task(), agent, cfg.max_steps)
        assert isinstance(path, fast.FastMaze), path
    finally:
        world.close()
    assert_same_run(*both(cfg, 5, 20))


def test_growth_past_every_initial_capacity_gives_the_same_numbers():
    """delta 0, chi 0 on the TD error: a codeword at almost every new position, so the codebook
    (64), Q and the working set (16) all double inside trials, at the reference path's
    moments."""
    cfg = _small(chi=0.0, delta=0.0, chi_test="magnitude", chi_signal="td_error")
    ref, fst = both(cfg.replace(merge_every=0), 2, 20)
    assert ref[1]["n_cells"] > 128
    assert_same_run(ref, fst)


def test_a_resumed_fast_run_equals_an_uninterrupted_reference_run(tmp_path):
    cfg = _small(chi=0.3)
    ref = run(cfg, 4, 30, False)
    run(cfg, 4, 12, True, out=tmp_path / "r", save_every=4)
    res2 = run(cfg, 4, 18, True, out=tmp_path / "r", resume=tmp_path / "r" / "checkpoint.npz")
    assert res2[0][-1].trial == 30
    assert_same_run((ref[0][12:], ref[1]), res2)


def test_numbas_generator_draws_numpys_stream():
    """The kernel's premise: numba's Generator methods give NumPy's values from the same bit
    generator and leave it in the same state (random, integers, zipf interleaved)."""
    from numba import njit

    @njit
    def draws(rng, n, mu):
        out = np.empty(n)
        for i in range(n):
            k = i % 4
            if k == 0:
                out[i] = rng.random()
            elif k == 1:
                out[i] = rng.integers(0, 4)
            elif k == 2:
                out[i] = rng.zipf(mu)
            else:
                out[i] = rng.integers(0, 3)
        return out

    for mu in (1.5, 2.0):
        a, b = np.random.default_rng(11), np.random.default_rng(11)
        got = draws(a, 4000, mu)
        want = np.empty(4000)
        for i in range(4000):
            k = i % 4
            if k == 0:
                want[i] = b.random()
            elif k == 1:
                want[i] = b.integers(4)
            elif k == 2:
                want[i] = b.zipf(mu)
            else:
                want[i] = b.integers(3)
        assert np.array_equal(got, want)
        assert a.bit_generator.state == b.bit_generator.state


def test_the_fast_path_says_why_it_is_off(monkeypatch):
    peg = run_config.load("peg_in_hole")
    world = peg.make_world()
    try:
        reason = fast.maze_path(world, peg.make_task(), peg.make_agent(0), 10)
        assert isinstance(reason, str) and "maze" in reason
    finally:
        world.close()
    cfg = _small()
    world = cfg.make_world()
    try:
        task, agent = cfg.make_task(), cfg.make_agent(0)
        assert isinstance(fast.maze_path(world, task, agent, 10), fast.FastMaze)
        tiles = cfg.replace(learner_kind="tiles").make_agent(0)
        assert "TileSarsa" in fast.maze_path(world, task, tiles, 10)
        wrapped = cfg.make_agent(0)
        wrapped.step = wrapped.step  # as the peers comparison's timer does
        assert "wrapped" in fast.maze_path(world, task, wrapped, 10)
        monkeypatch.setenv("TDAVQ_FAST", "0")
        assert fast.maze_path(world, task, agent, 10) == "TDAVQ_FAST=0"
        monkeypatch.delenv("TDAVQ_FAST")
        monkeypatch.setattr(fast, "_k", None)
        monkeypatch.setattr(fast, "_MISSING", "numba is not installed")
        assert "numba" in fast.maze_path(world, task, agent, 10)
    finally:
        world.close()
