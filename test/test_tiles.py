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
