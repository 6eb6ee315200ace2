"""The compiled fast path (tdavq_ros.fast) gives the reference path's numbers, bit for bit.

Each comparison trains the same configuration and seed twice, once stepping world.step,
task.step and learner.step in Python (use_fast=False) and once in the numba kernel (whole maze
trials over tables; peg steps beside PyBullet), and then compares everything a run leaves
behind: the trial log, Q, the codewords, visits, traces, every counter and both random streams.
The expected values are the reference path's own outputs: an independent computation of the
same thing, since the kernel shares no code with it.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdavq_ros import fast
from tdavq_ros.core.config import CHOICES
from tdavq_ros.experiments import peers_lineup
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
    tiles = cfg.learner_kind == "tiles"
    if cfg.task.kind == "maze":
        cls = fast.TileMaze if tiles else fast.FastMaze
    else:
        cls = fast.TilePeg if tiles else fast.FastPeg
    real = cls.run_trial

    def counted(self, trainer, info, obs):
        before = self.steps
        ok = real(self, trainer, info, obs)
        taken.append(self.steps - before if ok else 0)
        return ok

    cls.run_trial = counted
    try:
        fst = run(cfg, seed, trials, True, **kw)
    finally:
        cls.run_trial = real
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
        path = fast.path(world, cfg.make_task(), agent, cfg.max_steps)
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


def test_the_kernels_pcg64_draws_numpys_stream():
    """The kernel's premise: its PCG64 and its random, integers and zipf give NumPy's values
    from the same state and leave the Generator in NumPy's state (interleaved; a half-used
    32-bit word at the start; integers(1), which draws nothing; a range whose Lemire rejection
    bites about half the time; the full 32-bit range)."""
    from numba import njit

    from tdavq_ros.fast import rng

    ops = [
        ("random", None), ("integers", 8), ("zipf", 0), ("integers", 3), ("integers", 1),
        ("integers", 2**31 + 1), ("integers", 2**32),
    ]  # fmt: skip

    @njit
    def draws(rs, n, mu):
        out = np.empty(n)
        for i in range(n):
            k = i % 7
            if k == 0:
                out[i] = rng.random(rs)
            elif k == 1:
                out[i] = rng.integers(rs, 8)
            elif k == 2:
                out[i] = rng.zipf(rs, mu)
            elif k == 3:
                out[i] = rng.integers(rs, 3)
            elif k == 4:
                out[i] = rng.integers(rs, 1)
            elif k == 5:
                out[i] = rng.integers(rs, 2**31 + 1)
            else:
                out[i] = rng.integers(rs, 2**32)
        return out

    for seed, mu in ((11, 1.2), (12345, 2.0)):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        a.integers(5, dtype=np.uint32), b.integers(5, dtype=np.uint32)  # half a word left
        assert a.bit_generator.state["has_uint32"] == 1
        rs = rng.pack(a)
        got = draws(rs, 7000, mu)
        want = np.empty(7000)
        for i in range(7000):
            name, n = ops[i % 7]
            want[i] = b.random() if n is None else b.zipf(mu) if n == 0 else b.integers(n)
        rng.unpack(rs, a)
        assert np.array_equal(got, want)
        assert a.bit_generator.state == b.bit_generator.state
    with pytest.raises(TypeError, match="PCG64"):
        rng.pack(np.random.Generator(np.random.MT19937(0)))


PEG_VARIANTS = [
    (name, i)
    for name, exp in EXPERIMENTS.items()
    for i, v in enumerate(exp.variants)
    if run_config.load(v.task).task.kind == "peg"
]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize(("exp", "vi"), PEG_VARIANTS)
def test_every_peg_experiment_runs_the_same_on_both_paths(exp, vi, seed):
    """TD-AVQ and the grid on the peg at the paper's settings, 25 trials (about 15 000 steps
    of PyBullet each), two seeds: the states are not dyadic, so this is where the distances'
    order of summation and the stream's order are tested; and the kernel took every step."""
    cfg = EXPERIMENTS[exp].variants[vi].config(False)
    ref, fst = both(cfg, seed, 25)
    assert_same_run(ref, fst)
    assert sum(r.steps for r in ref[0]) > 10_000


def test_peg_growth_and_appends_run_the_same_on_both_paths():
    """chi 0 on the TD error, delta 0: the peg's codebook passes 64 codewords and the working
    set 16 rows inside trials, so the kernel asks for room and gets it from Python."""
    cfg = run_config.load("peg_in_hole").replace(max_steps=300, merge_every=0)
    cfg = cfg.with_learner(chi=0.0, delta=0.0, chi_test="magnitude", chi_signal="td_error")
    ref, fst = both(cfg, 3, 8)
    assert ref[1]["n_cells"] > 64
    assert_same_run(ref, fst)


def test_a_refused_peg_state_raises_the_reference_error_on_both_paths():
    """A state limit of 40 (scaled: x beyond 40 units): seed 1 starts inside it and walks out
    of it in its second trial. Both paths raise the learner's own error naming the value,
    inside that step (the learner is still in its trial), after the same steps, and leave the
    same learner and the same trial log behind."""
    cfg = run_config.load("peg_in_hole").replace(max_steps=400)
    cfg = cfg.with_learner(state_limit=40.0)
    out = []
    for use_fast in (False, True):
        world, agent = cfg.make_world(), cfg.make_agent(1)
        try:
            with pytest.raises(ValueError, match="out of range") as e:
                train(cfg, seed=1, trials=20, agent=agent, world=world, use_fast=use_fast)
            assert agent.in_trial and agent.trial == 1
            out.append((str(e.value), fast.run_state(agent, world)))
        finally:
            world.close()
    (msg_ref, st_ref), (msg_fast, st_fast) = out
    assert msg_ref == msg_fast and "component 0" in msg_ref
    assert_same_run(([], st_ref), ([], st_fast))


def test_the_fast_path_says_why_it_is_off(monkeypatch):
    peg = run_config.load("peg_in_hole")
    world = peg.make_world()
    try:
        task = peg.make_task()
        assert isinstance(fast.path(world, task, peg.make_agent(0), 10), fast.FastPeg)
        reason = fast.path(object(), task, peg.make_agent(0), 10)
        assert isinstance(reason, str) and "fast_step" in reason

        class Laggy(type(world)):  # a world whose step is not the one fast_step plays
            def step(self, action):
                return super().step(action)

        laggy = Laggy.__new__(Laggy)
        assert "Laggy overrides step" in fast.path(laggy, task, peg.make_agent(0), 10)
        world.step = world.step  # wrapped on the instance
        assert "replaced on the instance" in fast.path(world, task, peg.make_agent(0), 10)
        del world.step
        other = peg.make_agent(0)
        other.rng = np.random.Generator(np.random.MT19937(0))
        assert "PCG64" in fast.path(world, task, other, 10)
    finally:
        world.close()
    cfg = _small()
    world = cfg.make_world()
    try:
        task, agent = cfg.make_task(), cfg.make_agent(0)
        assert isinstance(fast.path(world, task, agent, 10), fast.FastMaze)
        assert "tabular maze" in fast.path(object(), task, agent, 10)
        world.move = world.move
        assert "replaced on the instance" in fast.path(world, task, agent, 10)
        del world.move
        tiles = cfg.replace(learner_kind="tiles")
        assert isinstance(fast.path(world, task, tiles.make_agent(0), 10), fast.TileMaze)
        many = tiles.replace(tiles={"n_tilings": 129}).make_agent(0)
        assert "more than 128 tilings" in fast.path(world, task, many, 10)
        wrapped = cfg.make_agent(0)
        wrapped.step = wrapped.step  # as the peers comparison's timer does
        assert "wrapped" in fast.path(world, task, wrapped, 10)
        monkeypatch.setenv("TDAVQ_FAST", "0")
        assert fast.path(world, task, agent, 10) == "TDAVQ_FAST=0"
        monkeypatch.delenv("TDAVQ_FAST")
        monkeypatch.setattr(fast, "_k", None)
        monkeypatch.setattr(fast, "_MISSING", "numba is not installed")
        assert "numba" in fast.path(world, task, agent, 10)
    finally:
        world.close()


@pytest.mark.parametrize("dim", [2, 5, 9])
def test_the_kernels_nearest_codeword_is_the_codebooks_on_states_that_round(dim):
    """Random codewords and queries of mixed magnitudes, and queries halfway between two
    codewords (ties up to rounding): the kernel's search and the reference's give the same
    index, and both give the argmin of distances summed in order in plain Python."""
    from tdavq_ros.core.quantizer import Codebook
    from tdavq_ros.fast import kernel

    rng = np.random.default_rng(dim)
    for _ in range(40):
        m = int(rng.integers(2, 300))
        cw = rng.normal(size=(m, dim)) * 10.0 ** rng.uniform(-3, 3, size=dim)
        cb = Codebook(dim)
        cb.replace_all(cw)
        for _ in range(25):
            i, j = rng.integers(m, size=2)
            x = (cw[i] + cw[j]) / 2 if rng.random() < 0.5 else cw[i] + rng.normal(size=dim)
            want = min(range(m), key=lambda k: (sum((a - b) ** 2 for a, b in zip(x, cw[k])), k))
            got = kernel._nearest(x, -1, m, cb._c, cb._half2)
            assert cb.nearest(x.tolist()) == got == want


class ScriptedPeg:
    """A peg world that plays a fixed list of observations (x, y m; Fx, Fy N; Mz N m) from
    the start of every trial, whatever the actions: the values can sit exactly on the task's
    and the learner's boundaries, which PyBullet's poses never do."""

    def __init__(self, script):
        self.script = script
        self.np_random = np.random.default_rng(0)
        self.i = 0

    def reset(self, *, seed=None, options=None):
        self.i = 0
        return self._obs(self.script[0]), {"position": self.script[0][:2]}

    @staticmethod
    def _obs(o):
        return {"pose": np.array(o[:2]), "wrench": np.array(o[2:])}

    def fast_step(self, action):
        assert type(action) is int and 0 <= action < 8, action
        self.i += 1
        return self.script[self.i]

    def step(self, action):
        return self._obs(self.fast_step(action)), 0.0, False, False, {}

    def close(self):
        pass


def _scripted(last):
    """The peg's task (half a step: 0.0025 m; inserted at y = -0.02 m) and a state limit that
    Mz = +-3 N m reaches exactly: moves of exactly half a step (not bumps) between bumps, forces
    beyond both ends of the grid's two bins per axis, the limit itself; then ``last``."""
    cfg = run_config.load("peg_in_hole").replace(max_steps=200, merge_every=3)
    cfg = cfg.with_learner(state_limit=3.0 * (1.0 / cfg.task.torque_scale), chi=0.2, delta=0.2)
    h = 0.5 * cfg.task.step * cfg.task.unit  # Task: half a step
    loop = [
        (h, 0.05, 60.0, 0.0, 3.0),  # dx = h: not a bump; Mz at +limit
        (h, 0.05, -60.0, 0.0, -3.0),  # a bump; Mz at -limit
        (0.0, 0.05, 0.0, 60.0, 1.0),
        (0.0, 0.05, 0.0, -60.0, 0.0),
        (0.0, 0.06, -41.0, 39.0, -0.5),
    ]
    script = [(0.0, 0.05, 0.0, 0.0, 0.0), *(loop * 12), last]
    return cfg, script


@pytest.mark.parametrize("kind", ["tdavq", "grid", "tiles"])
def test_peg_boundaries_judge_alike_on_both_paths(kind):
    """The scripted world's trial ends exactly at the insertion depth (the goal, not a bump);
    eight trials on each path agree in everything."""
    cfg, script = _scripted((0.0, -(cfg_depth := 4.0 * 0.005), 0.0, 0.0, 0.0))
    assert cfg_depth == cfg.task.insert_depth * cfg.task.unit  # Task's own product
    cfg = cfg.replace(learner_kind=kind)
    taken = fast.path(ScriptedPeg(script), cfg.make_task(), cfg.make_agent(2), cfg.max_steps)
    assert isinstance(taken, fast.TilePeg if kind == "tiles" else fast.FastPeg), taken
    runs = []
    for use_fast in (False, True):
        world, agent = ScriptedPeg(script), cfg.make_agent(2)
        _, res = train(cfg, seed=2, trials=8, agent=agent, world=world, use_fast=use_fast)
        runs.append((res, fast.run_state(agent, world)))
    assert [r.end for r in runs[0][0]] == ["goal"] * 8
    assert runs[0][0][0].steps == len(script) - 1
    assert_same_run(*runs)


def test_a_state_just_below_the_limit_is_refused_on_both_paths():
    cfg, script = _scripted((0.0, 0.05, 0.0, 0.0, -3.0000000001))
    msgs = []
    for use_fast in (False, True):
        world, agent = ScriptedPeg(script), cfg.make_agent(2)
        with pytest.raises(ValueError, match="component 4") as e:
            train(cfg, seed=2, trials=3, agent=agent, world=world, use_fast=use_fast)
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1]


def test_a_maze_with_states_that_round_runs_the_same_on_both_paths():
    """A state scale of 0.3 m: no scaled state is a short binary fraction, so the distances
    round, and the kernel's sums in order must be NumPy's (before the exact distances, such
    a run had to stay on the reference path)."""
    cfg = _small(chi=0.2, scale=(0.3, 0.3))
    x = cfg.make_agent(0).scale_state([0.5, 1.5])
    assert x[0] * 2**20 != np.floor(x[0] * 2**20)
    ref, fst = both(cfg, 7, 30)
    assert ref[1]["appends"] > 10
    assert_same_run(ref, fst)


def _tile_peers():
    out = {}
    for task in peers_lineup.TASKS:
        for p in peers_lineup.peers_for(task) + peers_lineup.ablation_for(task):
            if p.kind == "tiles":
                out[(task, p.name)] = p
    return out


TILE_PEERS = _tile_peers()


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize(("task", "name"), sorted(TILE_PEERS))
def test_every_tile_coding_peer_runs_the_same_on_both_paths(task, name, seed):
    """Tile coding as the peers comparison and the ablation run it, on their tasks: the maze
    over the tables (features from the learner's own coder), the peg beside PyBullet (features
    coded in the kernel from states that round); weights, traces, touched features and the
    random streams all equal, and the kernel took every step."""
    trials = 25 if task == "critical_maze" else 8
    cfg = peers_lineup.peer_config(task, TILE_PEERS[(task, name)], trials)
    ref, fst = both(cfg, seed, trials)
    assert_same_run(ref, fst)
    assert ref[1]["total_steps"] > 4000
    assert ref[1]["n_cells"] > 100


@pytest.mark.parametrize("traces", ["replacing", "accumulating"])
def test_tile_traces_that_decay_fast_are_dropped_and_renormalised_alike(traces):
    """lambda = 0.05: the stored traces' common factor falls below 1e-100 within a trial and
    is renormalised, and features whose traces fell below the cutoff are dropped every 32
    steps (both happen here: checked on the reference learner)."""
    cfg = _small(lam=0.05).replace(learner_kind="tiles", tiles={"traces": traces})
    agent = cfg.make_agent(4)
    renorm, drops = [], []
    step = agent.step

    def watched(g, x, terminal=False, bumped=False):
        zs, n = agent._zs, len(agent._act)
        u = step(g, x, terminal, bumped)
        renorm.append(agent._zs > zs)
        drops.append(len(agent._act) < n)
        return u

    agent.step = watched
    world = cfg.make_world()
    try:
        train(cfg, seed=4, trials=3, agent=agent, world=world, use_fast=False)
    finally:
        world.close()
    assert any(renorm) and any(drops)
    ref, fst = both(cfg, 4, 12)
    assert_same_run(ref, fst)


@pytest.mark.parametrize("n", [*range(1, 20), 31, 64, 127, 128])
def test_the_kernels_sum_of_a_features_weights_is_numpys(n):
    """w[f, u].sum() in NumPy (0.0 plus a pairwise sum) against the kernel's, on weights of
    mixed magnitudes where the order of summation shows."""
    from tdavq_ros.fast import tile_kernel

    rng = np.random.default_rng(n)
    for _ in range(200):
        w = rng.standard_normal((300, 3)) * 10.0 ** rng.integers(-8, 9, (300, 3))
        f = rng.choice(300, n, replace=False).astype(np.int64)
        assert tile_kernel._pairwise(w, f, 1) == w[f, 1].sum()


def test_a_peg_state_tile_coding_refuses_raises_alike_on_both_paths():
    """A non-finite force mid-trial: tile coding raises in its step, after the step's first
    half (traces set, counters moved), on both paths, and leaves the same learner behind."""
    cfg, script = _scripted((0.0, 0.05, float("nan"), 0.0, 0.0))
    peer = TILE_PEERS[("peg", "tiles 2x")]
    cfg = cfg.replace(learner_kind="tiles", tiles=peer.tiles)
    out = []
    for use_fast in (False, True):
        world, agent = ScriptedPeg(script), cfg.make_agent(2)
        with pytest.raises(ValueError, match="finite") as e:
            train(cfg, seed=2, trials=3, agent=agent, world=world, use_fast=use_fast)
        assert agent.in_trial and agent.trial_steps == len(script) - 1
        out.append((str(e.value), fast.run_state(agent, world)))
    assert out[0][0] == out[1][0]
    assert_same_run(([], out[0][1]), ([], out[1][1]))
