"""Property tests (hypothesis) of the quantizer, merging, numerical safety and checkpoints."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tdavq_ros.core import TDAVQ, Codebook, LearnerConfig, load, merge_candidates, save

coords = st.floats(-100.0, 100.0, allow_nan=False, width=64)


@st.composite
def codebook_and_queries(draw):
    dim = draw(st.integers(1, 5))
    m = draw(st.integers(1, 60))
    cw = np.array(
        draw(st.lists(st.lists(coords, min_size=dim, max_size=dim), min_size=m, max_size=m))
    )
    qs = np.array(
        draw(st.lists(st.lists(coords, min_size=dim, max_size=dim), min_size=1, max_size=20))
    )
    hints = draw(st.lists(st.integers(-1, m - 1), min_size=len(qs), max_size=len(qs)))
    return cw, qs, hints


@settings(max_examples=200, deadline=None)
@given(codebook_and_queries())
def test_quantizer_agrees_with_brute_force(data):
    cw, qs, hints = data
    cb = Codebook(cw.shape[1], capacity=2)
    for c in cw:
        cb.append(c)  # grows through several reallocations
    for x, h in zip(qs, hints):
        d = ((cw - x) ** 2).sum(axis=1)
        got = cb.nearest(x, h)
        # exact up to rounding of the ||c||^2 - 2 c.x form; ties may go to any minimiser
        assert d[got] <= d.min() + 1e-9 * (1.0 + (x**2).sum() + (cw**2).sum(axis=1).max())


def _random_learner(draw, dim, n_actions, m):
    cw = np.array(
        draw(
            st.lists(
                st.lists(coords, min_size=dim, max_size=dim),
                min_size=m,
                max_size=m,
                unique_by=lambda r: tuple(r),
            )
        )
    )
    q = np.array(
        draw(
            st.lists(
                st.lists(st.floats(-2, 2), min_size=n_actions, max_size=n_actions),
                min_size=m,
                max_size=m,
            )
        )
    )
    return cw, q


@settings(max_examples=150, deadline=None)
@given(
    st.data(),
    st.integers(1, 3),
    st.integers(1, 4),
    st.integers(2, 40),
    st.sampled_from(["snapshot", "sequential"]),
    st.sampled_from(["sum", "mean"]),
    st.sampled_from(["one_way", "mutual"]),
    st.floats(0.0, 3.0),
)
def test_merge_never_grows_and_averages(data, dim, n_actions, m, order, metric, pair, rho):
    cw, q = _random_learner(data.draw, dim, n_actions, m)
    cfg = LearnerConfig(
        dim=dim,
        n_actions=n_actions,
        rho=rho,
        merge_order=order,
        merge_metric=metric,
        merge_pair=pair,
    )
    a = TDAVQ.from_arrays(cfg, cw, q)
    pairs = brute_force_pairs(cw, q, rho, metric, pair)  # derived here, not by the product
    assert merge_candidates(cw, q, cfg) == pairs
    before, after = a.merge()
    assert before == m and after <= before and a.n_cells == after
    if order == "snapshot":
        # every new codeword is the midpoint of a qualifying pair with the pair's mean Q
        expected = {}
        used = set()
        for i, j in pairs:
            if i in used or j in used:
                continue
            used |= {i, j}
            expected[tuple((cw[i] + cw[j]) / 2)] = (q[i] + q[j]) / 2
        assert after == m - len(expected)
        keep = [k for k in range(m) if k not in used]
        np.testing.assert_array_equal(a.codewords[: len(keep)], cw[keep])
        np.testing.assert_array_equal(a.q[: len(keep)], q[keep])
        for c, qq in zip(a.codewords[len(keep) :], a.q[len(keep) :]):
            np.testing.assert_allclose(qq, expected[tuple(c)])
    assert (after < before) == bool(pairs)  # a qualifying pair is always merged


def brute_force_pairs(cw, q, rho, metric, pair):
    """Fig. 3's merge test by plain loops: c_j is c_i's unique nearest neighbour
    (||c_i - c_j|| < ||c_i - c_h|| for every other h), and the profiles differ by <= rho
    (sum of squared differences, or their mean over actions); ``mutual``: also i for j."""
    m, n = len(cw), len(q[0])

    def d2(i, j):
        return sum((float(a) - float(b)) ** 2 for a, b in zip(cw[i], cw[j]))

    nearest = {}
    for i in range(m):
        others = sorted((d2(i, j), j) for j in range(m) if j != i)
        if others and (len(others) == 1 or others[0][0] < others[1][0]):
            nearest[i] = others[0][1]
    out = []
    for i, j in sorted(nearest.items()):
        diff = sum((float(a) - float(b)) ** 2 for a, b in zip(q[i], q[j]))
        if metric == "mean":
            diff /= n
        if diff <= rho and (pair == "one_way" or nearest.get(j) == i):
            out.append((i, j))
    return out


def test_a_merge_worked_by_hand():
    """Codewords 0, 1, 5, 11 on a line. Nearest: 0->1, 1->0, 5->1 (4 < 6), 11->5. Profile
    differences (sum of squares over 2 actions): (0,1) 0.01 + 0 = 0.01; (2,1) 0.04 + 0.04 =
    0.08; (3,2) 0.25 + 0 = 0.25. With rho = 0.1 the pairs are (0,1), (1,0), (2,1); a snapshot
    pass merges 0 and 1 (2's partner is used), leaving 5, 11 and the midpoint 0.5 with the mean
    profile. ``mean`` halves the differences: (3,2) 0.125 still > 0.1. ``mutual``: only 0-1."""
    cw = np.array([[0.0], [1.0], [5.0], [11.0]])
    q = np.array([[0.1, 0.0], [0.0, 0.0], [0.2, 0.2], [0.7, 0.2]])
    cfg = LearnerConfig(dim=1, n_actions=2, rho=0.1)
    assert merge_candidates(cw, q, cfg) == [(0, 1), (1, 0), (2, 1)]
    assert merge_candidates(cw, q, cfg.replace(merge_pair="mutual")) == [(0, 1), (1, 0)]
    assert merge_candidates(cw, q, cfg.replace(rho=0.3, merge_metric="mean")) == [
        (0, 1), (1, 0), (2, 1), (3, 2)
    ]  # fmt: skip
    a = TDAVQ.from_arrays(cfg, cw, q)
    assert a.merge() == (4, 3)
    np.testing.assert_allclose(a.codewords[:, 0], [5.0, 11.0, 0.5])
    np.testing.assert_allclose(a.q, [[0.2, 0.2], [0.7, 0.2], [0.05, 0.0]])


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**31),
    st.floats(0.0, 0.99),
    st.floats(0.0, 1.0),
    st.sampled_from(["hold", "redraw", "self_td"]),
    st.sampled_from(["last", "accumulated"]),
)
def test_no_nan_for_finite_inputs(seed, gamma_lam, frac, bump, td_reward):
    # accumulating traces are stable when alpha * max trace <= 1, i.e. alpha <= 1 - gamma*lambda
    gamma = 0.99
    lam = min(gamma_lam / gamma, 1.0)
    alpha = max(1e-3, frac * (1.0 - gamma * lam))
    cfg = LearnerConfig(
        dim=3,
        n_actions=5,
        alpha=alpha,
        gamma=gamma,
        lam=lam,
        chi=0.3,
        delta=0.5,
        epsilon_start=0.5,
        epsilon_end=0.5,
        bump_rule=bump,
        td_reward=td_reward,
        epsilon_schedule="constant",
    )
    rng = np.random.default_rng(seed)
    a = TDAVQ(cfg, seed=seed)
    for _ in range(3):
        a.start_trial(rng.uniform(-5, 5, 3))
        for t in range(150):
            done = t == 149 or rng.random() < 0.01
            a.step(
                rng.uniform(-1e3, 1e3),
                rng.uniform(-5, 5, 3),
                terminal=done,
                bumped=rng.random() < 0.2,
            )
            if done:
                break
        a.end_trial()
        a.merge()
    assert np.all(np.isfinite(a.q)) and np.all(np.isfinite(a.codewords))


def _drive(a, rng, steps):
    out = []
    for _ in range(steps):
        u = a.step(float(rng.normal()), rng.uniform(-3, 3, 2), bumped=bool(rng.random() < 0.1))
        out.append(u)
    return out


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 60))
def test_save_load_is_identical_and_behaves_identically(tmp_path_factory, seed, split):
    cfg = LearnerConfig(
        dim=2,
        n_actions=4,
        chi=0.3,
        delta=0.4,
        epsilon_start=0.3,
        epsilon_end=0.3,
        epsilon_schedule="constant",
    )
    a = TDAVQ(cfg, seed=seed)
    rng = np.random.default_rng(seed)
    a.start_trial([0.0, 0.0])
    _drive(a, rng, split)  # mid-trial: traces, acc_reward and the RNG all matter
    path = save(a, tmp_path_factory.mktemp("ck") / "a.npz")
    b = load(path)
    np.testing.assert_array_equal(a.codewords, b.codewords)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_allclose(a.eligibility, b.eligibility, rtol=1e-15)
    assert (a.c_t, a.u_t, a.acc_reward, a.trial, a.total_steps) == (
        b.c_t,
        b.u_t,
        b.acc_reward,
        b.trial,
        b.total_steps,
    )
    r2 = np.random.default_rng(0)
    r2.bit_generator.state = rng.bit_generator.state  # the same world inputs for both
    assert _drive(a, rng, 40) == _drive(b, r2, 40)
    np.testing.assert_allclose(a.q, b.q, rtol=1e-12, atol=1e-12)


def test_a_codeword_between_two_equally_near_ones_has_no_unique_neighbour():
    """Three codewords at 0, 1, 2: the middle one's nearest is a tie, so it pairs with nobody
    (Fig. 3's strict inequality); the outer ones pair with it (worked by hand)."""
    cw = np.array([[0.0], [1.0], [2.0]])
    q = np.zeros((3, 2))
    assert merge_candidates(cw, q, LearnerConfig(dim=1, n_actions=2, rho=1.0)) == [(0, 1), (2, 1)]
