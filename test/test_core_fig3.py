"""Fig. 3 checked number by number on short trajectories worked out by hand."""

import numpy as np
import pytest

from tdavq_ros.core import FAITHFUL, TDAVQ, GridLearner, LearnerConfig

HAND = dict(
    dim=2,
    n_actions=2,
    chi=0.5,
    delta=1.0,
    alpha=0.5,
    gamma=0.9,
    lam=0.5,
    epsilon_start=0.0,
    epsilon_end=0.0,
    tie_break="first",
    chi_test="magnitude",
    td_reward="accumulated",
    terminal_rule="td",
    bump_rule="self_td",
    new_q="init",
)


def test_hand_worked_trajectory():
    a = TDAVQ(LearnerConfig(**HAND), seed=0)
    # Initialize c_1 = initial state; Q = 0; greedy with ties to the first action
    assert a.start_trial([0.0, 0.0]) == 0
    np.testing.assert_array_equal(a.codewords, [[0.0, 0.0]])

    # 1: same cell, g = 0: acc stays 0 (|0| <= chi), the action is held, nothing learned
    assert a.step(0.0, [0.5, 0.0]) == 0
    assert (a.n_cells, a.acc_reward, a.td_updates) == (1, 0.0, 0)

    # 2: same cell, g = -1: |acc| = 1 > chi and ||c_1 - x|| = 1.5 > delta -> append c_2 = x
    assert a.step(-1.0, [1.5, 0.0]) == 0
    np.testing.assert_array_equal(a.codewords, [[0.0, 0.0], [1.5, 0.0]])
    assert (a.c_t, a.acc_reward, a.td_updates) == (1, 0.0, 0)
    np.testing.assert_array_equal(a.q, np.zeros((2, 2)))

    # 3: into c_1 with g = -0.5: tau = -0.5 + 0.9*Q(c1,0) - Q(c2,0) = -0.5
    #    zeta(c2,0) = 1; Q(c2,0) = 0.5 * -0.5 * 1 = -0.25; zeta *= 0.45
    assert a.step(-0.5, [0.4, 0.0]) == 0
    np.testing.assert_allclose(a.q, [[0.0, 0.0], [-0.25, 0.0]])
    np.testing.assert_allclose(a.eligibility, [[0.0, 0.0], [0.45, 0.0]])
    assert a.c_t == 0

    # 4: terminal in c_2 with g = 2: tau = 2 - Q(c1,0) = 2 (no bootstrap)
    #    zeta(c1,0) = 1; Q += 0.5*2*zeta: Q(c1,0) = 1, Q(c2,0) = -0.25 + 0.45 = 0.2
    assert a.step(2.0, [1.6, 0.0], terminal=True) == -1
    np.testing.assert_allclose(a.q, [[1.0, 0.0], [0.2, 0.0]])
    np.testing.assert_allclose(a.eligibility, [[0.45, 0.0], [0.2025, 0.0]])
    a.end_trial()
    np.testing.assert_array_equal(a.eligibility, np.zeros((2, 2)))  # trace_reset = trial
    assert (a.trial, a.total_steps, a.td_updates, a.appends) == (1, 4, 2, 2)


def test_accumulated_reward_enters_td_and_last_reward_option():
    for td_reward, expected in (("accumulated", -0.5 * 1.5), ("last", -0.5 * 0.5)):
        cfg = LearnerConfig(**{**HAND, "chi": 10.0, "td_reward": td_reward})
        a = TDAVQ.from_arrays(cfg, [[0.0, 0.0], [3.0, 0.0]], np.zeros((2, 2)))
        a.start_trial([0.0, 0.0])
        a.step(-1.0, [0.5, 0.0])  # inside c_1: acc = -1 (no split, chi = 10)
        a.step(-0.5, [2.0, 0.0])  # into c_2: r = acc + g = -1.5, or g = -0.5
        assert a.q[0, 0] == pytest.approx(expected)


def test_bump_rules():
    cfg = LearnerConfig(**{**HAND, "delta": 5.0, "bump_rule": "self_td"})
    a = TDAVQ(cfg, seed=0)
    a.start_trial([0.0, 0.0])
    # a bump within delta of the own codeword: no append; self_td makes a self-transition
    # tau = -1 + 0.9*Q(c,u') - Q(c,0) with u' drawn before the update (ties -> 0): tau = -1
    assert a.step(-1.0, [0.0, 0.0], bumped=True) == 0
    assert a.q[0, 0] == pytest.approx(-0.5)
    # the next bump: Q(c,0) = -0.5 < Q(c,1) = 0 so the greedy choice is now action 1
    assert a.step(-1.0, [0.0, 0.0], bumped=True) == 1

    held = TDAVQ(LearnerConfig(**{**HAND, "delta": 5.0, "bump_rule": "hold"}), seed=0)
    held.start_trial([0.0, 0.0])
    for _ in range(50):  # literal Fig. 3: the bumping action repeats forever, nothing learned
        assert held.step(-1.0, [0.0, 0.0], bumped=True) == 0
    assert held.td_updates == 0 and held.n_cells == 1 and held.acc_reward == -50.0


def test_signed_chi_never_splits_on_penalties():
    cfg = LearnerConfig(**{**HAND, "chi_test": "signed"})
    a = TDAVQ(cfg, seed=0)
    a.start_trial([0.0, 0.0])
    for i in range(1, 20):
        a.step(-1.0, [float(i), 0.0])
    assert a.n_cells == 1
    b = TDAVQ(LearnerConfig(**HAND), seed=0)  # magnitude
    b.start_trial([0.0, 0.0])
    for i in range(1, 20):
        b.step(-1.0, [float(i), 0.0])
    assert b.n_cells > 1


def test_literal_terminal_loses_goal_inside_cell_td_rule_keeps_it():
    lit = TDAVQ(LearnerConfig(**{**HAND, "terminal_rule": "literal", "chi": 10.0}), seed=0)
    lit.start_trial([0.0, 0.0])
    lit.step(5.0, [0.5, 0.0], terminal=True)  # goal inside the only cell
    assert lit.q.max() == 0.0  # the reward only fed acc_reward and is gone
    td = TDAVQ(LearnerConfig(**{**HAND, "chi": 10.0}), seed=0)
    td.start_trial([0.0, 0.0])
    td.step(5.0, [0.5, 0.0], terminal=True)
    assert td.q[0, 0] == pytest.approx(0.5 * 5.0)


def test_terminal_td_target_is_the_reward_accumulated_in_the_cell():
    """In one cell: a step of -0.1 (no bump: nothing learnt, acc = -0.1), then the goal with
    1.0. td rule: target acc + g = 0.9, no bootstrap; Q(c1, N) = 0 + 0.5 * 0.9 * 1 = 0.45
    (alpha 0.5, trace 1). Two steps counted in the trial; ``last`` would use 1.0 -> 0.5."""
    a = TDAVQ(LearnerConfig(**{**HAND, "chi": 10.0}), seed=0)
    a.start_trial([0.0, 0.0])
    assert a.step(-0.1, [0.3, 0.0]) == 0 and a.q[0, 0] == 0.0
    assert a.acc_reward == pytest.approx(-0.1) and a.trial_steps == 1
    assert a.step(1.0, [0.5, 0.0], terminal=True) == -1
    assert a.q[0, 0] == pytest.approx(0.45) and a.trial_steps == 2 and a.total_steps == 2
    assert a.acc_reward == 0.0 and not a.in_trial
    b = TDAVQ(LearnerConfig(**{**HAND, "chi": 10.0, "td_reward": "last"}), seed=0)
    b.start_trial([0.0, 0.0])
    b.step(-0.1, [0.3, 0.0])
    b.step(1.0, [0.5, 0.0], terminal=True)
    assert b.q[0, 0] == pytest.approx(0.5)


def test_delta_strict_versus_inclusive():
    for test, cells in (("strict", 1), ("inclusive", 2)):
        a = TDAVQ(LearnerConfig(**{**HAND, "delta_test": test}), seed=0)
        a.start_trial([0.0, 0.0])
        a.step(-1.0, [1.0, 0.0])  # exactly delta away
        assert a.n_cells == cells


def test_new_codeword_q_from_parent_option():
    cfg = LearnerConfig(**{**HAND, "new_q": "parent"})
    a = TDAVQ.from_arrays(cfg, [[0.0, 0.0]], [[0.3, -0.2]])
    a.start_trial([0.0, 0.0])
    a.step(-1.0, [2.0, 0.0])
    np.testing.assert_array_equal(a.q, [[0.3, -0.2], [0.3, -0.2]])


def test_faithful_preset_is_the_first_choice_of_every_option():
    cfg = LearnerConfig(**FAITHFUL)
    assert cfg.chi_test == "signed" and cfg.bump_rule == "hold" and cfg.terminal_rule == "literal"
    assert cfg.td_reward == "last" and cfg.merge_metric == "sum"


def test_epsilon_schedule():
    cfg = LearnerConfig(epsilon_start=1.0, epsilon_end=0.1, epsilon_decay_trials=10)
    assert cfg.epsilon(0) == 1.0 and cfg.epsilon(5) == pytest.approx(0.55)
    assert cfg.epsilon(10) == pytest.approx(0.1) and cfg.epsilon(1000) == pytest.approx(0.1)
    ex = cfg.replace(epsilon_schedule="exponential")
    assert ex.epsilon(0) == 1.0 and ex.epsilon(10) == pytest.approx(0.1)
    assert 0.1 < ex.epsilon(5) < 0.55
    a = TDAVQ(cfg, seed=0)
    a.start_trial([0.0, 0.0])
    a.end_trial()
    assert a.epsilon == pytest.approx(cfg.epsilon(1))


def test_grid_learner_same_td_rule():
    cfg = LearnerConfig(**HAND)
    g = GridLearner(cfg, low=[0, 0], high=[4, 1], cell=[1, 1])
    assert g.n_cells == 4
    g.start_trial([0.5, 0.5])
    assert g.step(0.0, [0.7, 0.5]) == 0  # same grid cell: held
    g.step(-1.0, [1.5, 0.5])  # next cell: tau = -1, Q(cell0, 0) = -0.5
    assert g.q[0, 0] == pytest.approx(-0.5) and g.n_cells == 4
    np.testing.assert_allclose(g.codewords[:2], [[0.5, 0.5], [1.5, 0.5]])


def test_scale_makes_units_comparable():
    cfg = LearnerConfig(dim=2, n_actions=2, scale=(1.0, 10.0), delta=1.0, chi=0.5)
    a = TDAVQ(cfg, seed=0)
    a.start_trial([0.0, 0.0])
    a.step(-1.0, [0.0, 9.0])  # 9 N / 10 = 0.9 scaled: within delta, no split
    assert a.n_cells == 1
    a.step(-1.0, [0.0, 11.0])  # 1.1 scaled: split
    assert a.n_cells == 2
    np.testing.assert_allclose(a.codewords[1], [0.0, 11.0])


def test_working_set_td_matches_a_dense_pass_over_every_pair():
    """The learner updates only the rows entered since the traces were cleared (its working
    set). A dense TD(lambda) over the whole table, written here from Fig. 3 with the same
    stored-trace arithmetic (zeta = z * zs: z(c,u) += 1/zs, Q += z * (alpha*tau*zs) for every
    pair, zs *= gamma*lambda, all cleared at a trial's end), must give the same Q bit for bit on a
    1600-cell grid with a random walk."""
    cfg = LearnerConfig(**{**HAND, "epsilon_start": 0.3, "epsilon_end": 0.3, "tie_break": "random"})
    g = GridLearner(cfg, low=[0, 0], high=[40, 40], cell=[1, 1], seed=5)
    q = np.full((1600, cfg.n_actions), cfg.q_init)
    z = np.zeros_like(q)
    zs = 1.0

    def ref_td(tau: float, c: int, u: int) -> None:
        nonlocal zs
        z[c, u] += 1.0 / zs
        q[:] += z * (cfg.alpha * tau * zs)
        zs *= cfg.gamma * cfg.lam

    rng = np.random.default_rng(0)
    orig = g._td

    def spy(tau: float, c: int, u: int) -> None:
        ref_td(tau, c, u)
        orig(tau, c, u)

    g._td = spy
    for _ in range(5):
        x = rng.uniform(0, 40, 2)
        g.start_trial(x)
        for _ in range(200):
            x = np.clip(x + rng.normal(0, 1, 2), 0, 39.9)
            g.step(float(rng.normal()), x, bumped=bool(rng.random() < 0.1))
        g.end_trial()
        z[:] = 0.0
        zs = 1.0
    assert g.td_updates > 500
    assert 0 < np.count_nonzero(np.any(g.q != cfg.q_init, axis=1)) < 1600
    np.testing.assert_array_equal(g.q, q)
