"""Tile coding with linear SARSA(lambda): active tiles, offsets, a hand-worked update."""

import numpy as np
import pytest

from tdavq_ros.core import LearnerConfig
from tdavq_ros.core.tiles import TileCoder, TileSarsa


def test_active_tiles_for_known_points_and_offsets():
    tc = TileCoder(low=[0.0, 0.0], high=[4.0, 2.0], tile=[1.0, 1.0], n_tilings=2)
    assert tc.shape == (5, 3) and tc.per_tiling == 15 and tc.n_features == 30
    # tiling 0: no offset -> (1.2, 0.4) is tile (1, 0) = 1*3 + 0 = 3
    # tiling 1: offset by half a tile -> (1.7, 0.9) is tile (1, 0), index 15 + 3 = 18
    np.testing.assert_array_equal(tc.active(np.array([1.2, 0.4])), [3, 18])
    # (1.6, 0.6): tiling 0 tile (1, 0) = 3; tiling 1 (2.1, 1.1) tile (2, 1) = 15 + 7 = 22
    np.testing.assert_array_equal(tc.active(np.array([1.6, 0.6])), [3, 22])
    # outside the box is clipped to the edge tiles
    np.testing.assert_array_equal(tc.active(np.array([-5.0, 9.0])), [2, 17])


def test_hand_worked_sarsa_update():
    cfg = LearnerConfig(
        dim=1, n_actions=2, alpha=0.5, gamma=0.9, lam=0.5, epsilon_start=0.0, epsilon_end=0.0
    )
    a = TileSarsa(cfg, low=[0.0], high=[4.0], tile=[1.0], n_tilings=1, seed=0)
    assert a.start_trial(np.array([0.5])) in (0, 1)
    a.u_t = 0  # take action 0 in tile 0
    # reward 1, next state in tile 2; Q(tile2, .) = 0 so delta = 1 - 0; w[0, 0] += 0.5 * 1
    u = a.step(1.0, np.array([2.5]))
    assert a.w[0, 0] == pytest.approx(0.5)
    assert a.eligibility[0, 0] == pytest.approx(0.45)  # decayed by gamma * lambda
    a.u_t = 1
    # terminal reward 0: delta = 0 - w[2, 1] = 0 -> nothing moves; replacing trace on (2, 1)
    a.step(0.0, np.array([2.5]), terminal=True)
    assert a.w[0, 0] == pytest.approx(0.5) and a.w[2, 1] == 0.0
    assert u in (0, 1) and a.n_cells == 2 * 2  # tiles 0 and 2 touched, 2 actions each


def test_terminal_update_reaches_earlier_tiles_through_traces():
    cfg = LearnerConfig(
        dim=1, n_actions=1, alpha=1.0, gamma=1.0, lam=1.0, epsilon_start=0.0, epsilon_end=0.0
    )
    a = TileSarsa(cfg, low=[0.0], high=[3.0], tile=[1.0], n_tilings=1, traces="accumulating")
    a.start_trial(np.array([0.5]))
    a.step(0.0, np.array([1.5]))
    a.step(2.0, np.array([2.5]), terminal=True)  # delta = 2 reaches tiles 0 and 1 (z = 1)
    np.testing.assert_allclose(a.w[:3, 0], [2.0, 2.0, 0.0])


def test_bad_input():
    cfg = LearnerConfig(dim=2, n_actions=2)
    a = TileSarsa(cfg, low=[0, 0], high=[1, 1], tile=[0.5, 0.5])
    with pytest.raises(ValueError, match="finite"):
        a.start_trial(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="traces"):
        TileSarsa(cfg, low=[0, 0], high=[1, 1], tile=[0.5, 0.5], traces="dutch")


@pytest.mark.parametrize("traces", ["replacing", "accumulating"])
def test_lazy_update_equals_a_dense_sweep(traces):
    """The O(n_tilings) lazy update against the textbook one (every weight, every step)."""
    cfg = LearnerConfig(
        dim=2, n_actions=3, alpha=0.3, gamma=0.9, lam=0.8, epsilon_start=0.3, epsilon_end=0.3
    )
    a = TileSarsa(cfg, low=[0, 0], high=[3, 3], tile=[1, 1], n_tilings=4, traces=traces, seed=1)
    rng = np.random.default_rng(2)
    w = np.zeros_like(a.w)
    alpha = cfg.alpha / 4
    for _trial in range(6):
        x = rng.uniform(0, 3, 2)
        u = a.start_trial(x)
        z = np.zeros_like(w)
        for t in range(150):  # > 50 steps: several renormalisations per trial
            f = a.coder.active(x)
            if traces == "replacing":
                z[f] = 0.0
                z[f, u] = 1.0
            else:
                z[f, u] += 1.0
            x2 = np.clip(x + rng.normal(0, 0.4, 2), 0, 3)
            g = float(rng.normal())
            terminal = t == 149 and _trial % 2 == 0
            u2 = a.step(g, x2, terminal=terminal)
            q_sa = w[f, u].sum()
            if terminal:
                w += alpha * (g - q_sa) * z
                break
            f2 = a.coder.active(x2)
            w += alpha * (g + cfg.gamma * w[f2, u2].sum() - q_sa) * z
            z *= cfg.gamma * cfg.lam
            x, u = x2, u2
        a.end_trial()
        np.testing.assert_allclose(a.w, w, rtol=1e-9, atol=1e-9)


def _ref_active(x, low, high, tile, n):
    """Textbook tile indices, written out per dimension: tiling k is shifted by k/n of a tile;
    each dimension has ceil((high - low) / tile) + 1 tiles, indices clipped to the edge."""
    shape = [int(np.ceil((h - lo) / t)) + 1 for lo, h, t in zip(low, high, tile)]
    per = int(np.prod(shape))
    out = []
    for k in range(n):
        flat = 0
        for d in range(len(low)):
            i = int(np.floor((x[d] - low[d] + k / n * tile[d]) / tile[d]))
            flat = flat * shape[d] + min(max(i, 0), shape[d] - 1)
        out.append(k * per + flat)
    return shape, out


def test_active_tiles_match_the_textbook_formula_off_the_unit_box():
    low, high, tile, n = [-1.0, 2.0], [2.0, 3.5], [0.5, 0.25], 3
    tc = TileCoder(low=low, high=high, tile=tile, n_tilings=n)
    # by hand: ceil(3 / 0.5) + 1 = 7 and ceil(1.5 / 0.25) + 1 = 7 tiles per dimension
    assert tc.shape == (7, 7) and tc.per_tiling == 49 and tc.n_features == 147
    # (0.1, 2.6): tiling 0 -> (floor(1.1/0.5), floor(0.6/0.25)) = (2, 2) -> 2*7 + 2 = 16;
    # tiling 1 shifts by (1/6, 1/12): (floor(1.2667/0.5), floor(0.6833/0.25)) = (2, 2) -> 49+16;
    # tiling 2 by (1/3, 1/6): (floor(1.4333/0.5), floor(0.7667/0.25)) = (2, 3) -> 98+17
    np.testing.assert_array_equal(tc.active(np.array([0.1, 2.6])), [16, 65, 115])
    rng = np.random.default_rng(3)
    for x in rng.uniform([-2.0, 1.0], [3.0, 4.5], size=(300, 2)):
        shape, ref = _ref_active(x, low, high, tile, n)
        assert tuple(shape) == tc.shape
        np.testing.assert_array_equal(tc.active(x), ref)


@pytest.mark.parametrize(
    "low, high, tile, n",
    [
        ([0.0, 0.0], [0.0, 1.0], [0.5, 0.5], 2),  # high == low in one dimension
        ([0.0, 0.0], [1.0, -1.0], [0.5, 0.5], 2),  # high < low
        ([0.0, 0.0], [1.0, 1.0], [0.5, 0.0], 2),  # a zero tile
        ([0.0, 0.0], [1.0, 1.0], [-0.5, 0.5], 2),  # a negative tile
        ([0.0, 0.0], [1.0, 1.0], [0.5, 0.5], 0),  # no tiling
    ],
)
def test_tile_coder_refuses_each_bad_box_alone(low, high, tile, n):
    msg = "tile coder needs high > low, tile > 0 and n_tilings >= 1"
    with pytest.raises(ValueError, match=f"^{msg}$"):
        TileCoder(low=low, high=high, tile=tile, n_tilings=n)


def test_tiles_in_the_states_own_units_are_scaled_like_the_learner():
    """With scale = (2, 0.5) the box, the tiles and every state are divided by the scale."""
    cfg = LearnerConfig(dim=2, n_actions=2, scale=[2.0, 0.5], q_init=1.0)
    a = TileSarsa(cfg, low=[-2.0, 1.0], high=[4.0, 1.75], tile=[1.0, 0.125], n_tilings=3)
    np.testing.assert_allclose(a.coder.low, [-1.0, 2.0])
    np.testing.assert_allclose(a.coder.high, [2.0, 3.5])
    np.testing.assert_allclose(a.coder.tile, [0.5, 0.25])
    x = np.array([0.2, 1.3])  # (0.1, 2.6) scaled: the hand-worked point above
    np.testing.assert_array_equal(a._features(x), [16, 65, 115])
    # q_init is the value of every (state, action): each of the 3 active weights holds 1/3
    np.testing.assert_allclose(a.w, 1.0 / 3.0)
    np.testing.assert_allclose(a._q(a._features(x)), [1.0, 1.0])


def test_tile_sarsa_counters_and_trial_bookkeeping():
    cfg = LearnerConfig(
        dim=1, n_actions=2, epsilon_start=0.5, epsilon_end=0.1, epsilon_decay_trials=4
    )
    a = TileSarsa(cfg, low=[0.0], high=[4.0], tile=[1.0], n_tilings=2, seed=0)
    assert (a.trial, a.total_steps, a.trial_steps, a.u_t, a.in_trial) == (0, 0, 0, -1, False)
    assert a.epsilon == cfg.epsilon(0) == 0.5 and a.ez_until == 0
    a.end_trial()  # nothing open: nothing counted
    assert a.trial == 0
    with pytest.raises(RuntimeError, match=r"^step\(\) called outside a trial: call start_trial"):
        a.step(0.0, np.array([1.0]))
    a.start_trial(np.array([0.5]))
    assert a.in_trial
    with pytest.raises(ValueError, match=r"^reward must be finite, got nan$"):
        a.step(float("nan"), np.array([1.0]))
    for k in range(1, 4):
        assert a.step(0.0, np.array([0.5 + k])) in (0, 1)
        assert (a.trial_steps, a.total_steps) == (k, k)
    assert a.step(1.0, np.array([3.9]), terminal=True) == -1
    assert not a.in_trial and (a.trial_steps, a.total_steps) == (4, 4)
    a.end_trial()
    assert (a.trial, a.u_t, a.ez_until) == (1, -1, 0) and a.epsilon == cfg.epsilon(1) == 0.4
    a.end_trial()  # closing twice counts once
    assert a.trial == 1 and a.epsilon == 0.4
    a.start_trial(np.array([0.5]))
    assert a.trial_steps == 0 and a.total_steps == 4
    with pytest.raises(ValueError, match=r"^tile coding decides on every step: persistence"):
        TileSarsa(LearnerConfig(dim=1, persistence="none"), low=[0.0], high=[1.0], tile=[0.5])


def test_tile_policy_uses_the_rng_only_to_explore_or_break_ties():
    cfg = LearnerConfig(dim=1, n_actions=3, epsilon_start=0.0, epsilon_end=0.0)
    a = TileSarsa(cfg, low=[0.0], high=[4.0], tile=[1.0], n_tilings=1, seed=0)
    f = a._features(np.array([0.5]))
    a.w[f[0]] = [0.0, 2.0, 1.0]  # a unique best: no draw at all at epsilon 0
    before = a.rng.bit_generator.state
    assert [a._policy(f) for _ in range(20)] == [1] * 20
    assert a.rng.bit_generator.state == before
    a.w[f[0]] = [2.0, 0.0, 2.0]  # a tie between 0 and 2: each drawn, never 1
    picks = [a._policy(f) for _ in range(200)]
    assert set(picks) == {0, 2} and 60 < picks.count(0) < 140


def test_renormalised_traces_keep_the_dense_sweep():
    """gamma * lambda = 0.09: the stored traces' common factor passes 1e-100 within ~96 steps,
    so a 300-step trial renormalises three times; the weights still follow the textbook update
    (every weight, every step, true traces), accumulating traces so none is ever replaced."""
    cfg = LearnerConfig(
        dim=1, n_actions=2, alpha=0.5, gamma=0.3, lam=0.3, epsilon_start=0.5, epsilon_end=0.5
    )
    a = TileSarsa(cfg, low=[0.0], high=[2.0], tile=[1.0], n_tilings=1, traces="accumulating")
    w = np.zeros_like(a.w)
    z = np.zeros_like(w)
    x = np.array([0.5])
    u = a.start_trial(x)
    renorms = 0
    for t in range(300):
        f = a.coder.active(x)
        z[f, u] += 1.0
        x2 = np.array([0.5 if t % 2 else 1.5])  # two tiles in turn: their traces never vanish
        g = 1.0 if t % 7 == 0 else -0.25
        zs_before = a._zs
        u2 = a.step(g, x2)
        renorms += a._zs > zs_before
        f2 = a.coder.active(x2)
        w += cfg.alpha * (g + cfg.gamma * w[f2, u2].sum() - w[f, u].sum()) * z
        z *= cfg.gamma * cfg.lam
        x, u = x2, u2
    assert renorms >= 3
    np.testing.assert_allclose(a.w, w, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.eligibility, z, rtol=1e-12, atol=1e-300)


def test_eight_tilings_by_default_and_trials_count_up():
    cfg = LearnerConfig(dim=1, n_actions=2)
    a = TileSarsa(cfg, low=[0.0], high=[4.0], tile=[1.0])
    assert a.coder.n_tilings == 8 and a.alpha == cfg.alpha / 8
    for k in (1, 2, 3):
        a.start_trial(np.array([0.5]))
        a.step(0.0, np.array([1.5]))
        a.end_trial()
        assert a.trial == k


def test_exploring_draws_every_action_including_the_first():
    # epsilon 1: uniform actions whatever Q says (Q favours action 2 here)
    cfg = LearnerConfig(dim=1, n_actions=3, epsilon_start=1.0, epsilon_end=1.0)
    a = TileSarsa(cfg, low=[0.0], high=[4.0], tile=[1.0], n_tilings=1, seed=2)
    f = a._features(np.array([0.5]))
    a.w[f[0]] = [0.0, 0.0, 5.0]
    picks = [a._policy(f) for _ in range(600)]
    assert all(140 < picks.count(u) < 260 for u in range(3)), [picks.count(u) for u in range(3)]
