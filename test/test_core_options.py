"""Options beyond the literal Fig. 3: ez-greedy exploration, no persistence, the chi signal.

Expected values are derived by hand or by replaying the documented random draws on an
independent generator, never by asking the learner.
"""

import math

import numpy as np
import pytest

from tdavq_ros.core import TDAVQ, GridLearner, LearnerConfig, load, save
from tdavq_ros.core.learner import ez_duration
from tdavq_ros.core.tiles import TileSarsa

EXPLORE = dict(dim=2, n_actions=4, epsilon_start=1.0, epsilon_end=1.0, epsilon_schedule="constant")


def test_ez_duration_follows_the_zeta_distribution():
    # p(n) = n^-2 / zeta(2), zeta(2) = pi^2 / 6
    cfg = LearnerConfig(exploration="ez", ez_mu=2.0, ez_max=10**9)
    rng = np.random.default_rng(1)
    n = np.array([ez_duration(rng, cfg) for _ in range(100_000)])
    for k in (1, 2, 3):
        p = 6.0 / math.pi**2 / k**2
        sigma = math.sqrt(p * (1 - p) / len(n))
        assert abs((n == k).mean() - p) < 4 * sigma, k
    # a heavier exponent: p(1) = 1 / zeta(3), zeta(3) = 1.2020569...
    cfg3 = LearnerConfig(exploration="ez", ez_mu=3.0)
    n3 = np.array([ez_duration(rng, cfg3) for _ in range(100_000)])
    p1 = 1 / 1.2020569031595942
    assert abs((n3 == 1).mean() - p1) < 4 * math.sqrt(p1 * (1 - p1) / len(n3))


def test_ez_duration_is_capped():
    cfg = LearnerConfig(exploration="ez", ez_mu=1.2, ez_max=5)
    rng = np.random.default_rng(2)
    n = np.array([ez_duration(rng, cfg) for _ in range(20_000)])
    assert n.min() == 1 and n.max() == 5
    # P(n = 5) = P(zeta >= 5) = 1 - sum_{k<5} k^-1.2 / zeta(1.2); zeta(1.2) = 5.5915771...
    p5 = 1 - sum(k**-1.2 for k in range(1, 5)) / 5.591582441177796
    assert abs((n == 5).mean() - p5) < 4 * math.sqrt(p5 * (1 - p5) / len(n))


def _expected_ez_actions(seed: int, count: int, mu: float = 2.0, cap: int = 10000) -> list[int]:
    """Replay the draws with epsilon = 1: random() < eps, integers(4), zipf(mu) per run."""
    rng = np.random.default_rng(seed)
    out: list[int] = []
    while len(out) < count:
        rng.random()
        u = int(rng.integers(4))
        out += [u] * min(int(rng.zipf(mu)), cap)
    return out[:count]


def _alternating_cells(learner, n: int) -> list[int]:
    """Drive a learner whose every step changes cell; the actions it executed."""
    xs = [[0.25, 0.25], [0.75, 0.25]]
    acts = [learner.start_trial(xs[0])]
    for t in range(1, n):
        acts.append(learner.step(0.0, xs[t % 2]))
    return acts


def test_ez_greedy_repeats_the_exploratory_action_on_a_grid():
    cfg = LearnerConfig(**EXPLORE, exploration="ez", ez_mu=2.0)
    grid = GridLearner(cfg, [0, 0], [1, 1], [0.5, 0.5], seed=7)
    assert _alternating_cells(grid, 400) == _expected_ez_actions(7, 400)
    # plain epsilon-greedy re-decides at every cell change: runs of one
    plain = GridLearner(LearnerConfig(**EXPLORE), [0, 0], [1, 1], [0.5, 0.5], seed=7)
    rng = np.random.default_rng(7)
    expected = []
    for _ in range(400):
        rng.random()
        expected.append(int(rng.integers(4)))
    assert _alternating_cells(plain, 400) == expected


def test_ez_greedy_repeat_counts_steps_not_decisions():
    # TD-AVQ holds the action inside a cell; the ez run counts environment steps all the same:
    # two steps inside one cell then a cell change -> the run's third step is the third action
    cfg = LearnerConfig(**EXPLORE, exploration="ez", chi=1e9, ez_max=3)
    a = TDAVQ.from_arrays(cfg, np.array([[0.0, 0.0], [10.0, 0.0]]), np.zeros((2, 4)), seed=3)
    rng = np.random.default_rng(3)
    rng.random()
    u0 = int(rng.integers(4))
    n0 = min(int(rng.zipf(2.0)), 3)
    rng.random()
    u1 = int(rng.integers(4))
    acts = [a.start_trial([0.0, 0.0])] + [a.step(0.0, [0.1 * k, 0.0]) for k in (1, 2)]
    acts += [a.step(0.0, [9.0, 0.0]) for _ in range(3)]  # into the other cell
    # steps 1..n0 repeat u0; the decision at the cell change (step 3) repeats u0 only if n0 = 3
    assert acts[:3] == [u0] * 3
    assert acts[3] == (u0 if n0 == 3 else u1)


def test_ez_greedy_on_tile_coding():
    cfg = LearnerConfig(**EXPLORE, exploration="ez", ez_mu=2.0)
    t = TileSarsa(cfg, np.zeros(2), np.ones(2), np.full(2, 0.5), n_tilings=2, seed=11)
    assert _alternating_cells(t, 300) == _expected_ez_actions(11, 300)


def test_ez_greedy_with_epsilon_zero_is_greedy():
    kw = dict(dim=2, n_actions=4, epsilon_start=0.0, epsilon_end=0.0, tie_break="random")
    a = GridLearner(LearnerConfig(**kw), [0, 0], [1, 1], [0.5, 0.5], seed=5)
    b = GridLearner(LearnerConfig(**kw, exploration="ez"), [0, 0], [1, 1], [0.5, 0.5], seed=5)
    assert _alternating_cells(a, 200) == _alternating_cells(b, 200)


def test_without_persistence_every_step_redecides():
    cfg = LearnerConfig(**EXPLORE, chi=1e9)  # one cell for ever
    held = TDAVQ(cfg, seed=4)
    acts = [held.start_trial([0.0, 0.0])] + [held.step(0.0, [0.1 * k, 0.0]) for k in range(20)]
    assert len(set(acts)) == 1  # Fig. 3: held until the cell changes
    free = TDAVQ(cfg.replace(persistence="none"), seed=4)
    acts = [free.start_trial([0.0, 0.0])] + [free.step(0.0, [0.1 * k, 0.0]) for k in range(20)]
    rng = np.random.default_rng(4)
    expected = []
    for _ in range(21):
        rng.random()
        expected.append(int(rng.integers(4)))
    assert acts == expected
    assert free.td_updates == 0  # learning still waits for a cell change


HAND = dict(
    dim=1, n_actions=2, chi=0.5, delta=0.1, gamma=0.5, epsilon_start=0.0, epsilon_end=0.0,
    tie_break="first", bump_rule="hold",
)  # fmt: skip


def _steps_until_append(cfg: LearnerConfig, rewards: list[float], q=None) -> int:
    a = TDAVQ.from_arrays(cfg, np.zeros((1, 1)), np.zeros((1, 2)) if q is None else q)
    a.start_trial([0.0])
    a.set_action(0)
    for k, g in enumerate(rewards, 1):
        a.step(g, [0.2 * k])
        if a.n_cells > 1:
            return k
    return -1


def test_chi_signal_accumulated_and_discounted_by_hand():
    r = [-0.3, -0.3, -0.3, -0.3]
    # accumulated: -0.3, -0.6 (> chi at step 2)
    assert _steps_until_append(LearnerConfig(**HAND), r) == 2
    # discounted (gamma = 0.5): -0.3, -0.45, -0.525 (> chi at step 3)
    assert _steps_until_append(LearnerConfig(**HAND, chi_signal="discounted"), r) == 3


def test_chi_signal_td_error_by_hand():
    # Q(c, .) = [0, 1], held action 0: tau = acc + 0.5 * max Q - Q(c, 0) = acc + 0.5
    q = np.array([[0.0, 1.0]])
    cfg = LearnerConfig(**HAND, chi_signal="td_error")
    assert _steps_until_append(cfg, [0.0, 0.0, 0.0], q) == -1  # 0.5 is not > 0.5
    assert _steps_until_append(cfg, [0.0, 0.1], q) == 2  # 0.6 > 0.5
    assert _steps_until_append(LearnerConfig(**HAND), [0.0, 0.1], q) == -1  # acc 0.1 only


def test_new_open_trial_state_survives_a_checkpoint(tmp_path):
    cfg = LearnerConfig(**EXPLORE, exploration="ez", chi_signal="discounted")
    a = GridLearner(cfg, [0, 0], [1, 1], [0.5, 0.5], seed=9)
    _alternating_cells(a, 5)
    save(a, tmp_path / "c.npz")
    b = load(tmp_path / "c.npz")
    assert (b.ez_u, b.ez_until, b.acc_discounted, b.disc_pow) == (
        a.ez_u, a.ez_until, a.acc_discounted, a.disc_pow)  # fmt: skip
    xs = [[0.25, 0.25], [0.75, 0.25]]
    assert [a.step(0.0, xs[k % 2]) for k in range(50)] == [
        b.step(0.0, xs[k % 2]) for k in range(50)
    ]


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(ez_mu=1.0), "ez_mu must be > 1"),
        (dict(ez_max=0), "ez_max must be an integer >= 1"),
        (dict(exploration="boltzmann"), "exploration must be one of epsilon, ez"),
        (dict(persistence="trial"), "persistence must be one of cell, none"),
        (dict(chi_signal="value"), "chi_signal must be one of"),
    ],
)
def test_bad_option_values_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        LearnerConfig(**bad)


def test_tiles_refuse_persistence_none():
    with pytest.raises(ValueError, match="persistence"):
        TileSarsa(LearnerConfig(persistence="none"), np.zeros(2), np.ones(2), np.ones(2))


def test_a_frozen_learner_learns_nothing_and_adds_no_cell():
    """Evaluation: a bump 0.5 units from the codeword (within delta 1: the self-TD of the
    penalty) moves Q in a learning TD-AVQ, and one 2 units off (accReward -0.5 beyond chi 0.4,
    beyond delta) appends a codeword; frozen, neither happens."""
    from tdavq_ros.core import TDAVQ, LearnerConfig

    cfg = LearnerConfig(chi=0.4, delta=1.0, epsilon_start=0.0, epsilon_end=0.0, q_init=0.0)
    for frozen in (False, True):
        a = TDAVQ(cfg, seed=0)
        a.frozen = frozen
        a.start_trial([0.0, 0.0])
        a.step(-0.5, [0.5, 0.0], bumped=True)
        assert np.array_equal(a.q, np.zeros((1, 4))) == frozen
        a.step(-0.5, [2.0, 0.0], bumped=True)
        assert a.n_cells == (1 if frozen else 2)
