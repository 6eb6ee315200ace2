"""Contracts the mutation run found unchecked in the core: exact error messages, boundaries,
counters, the RNG drawn only when a rule needs it, the learner's scale, hints and growth of the
codebook, merged traces and visits, and checkpoints that must not unpickle.

Every expected value is worked out in the comment beside it or by brute force in the test.
"""

import numpy as np
import pytest
from test_core_edges import HAND, Q

from tdavq_ros.core import TDAVQ, CheckpointError, GridLearner, LearnerConfig, load, save
from tdavq_ros.core.checkpoint import read_extra, write
from tdavq_ros.core.quantizer import Codebook, UniformGrid
from tdavq_ros.core.tiles import TileSarsa


def _two_cells(**kw) -> TDAVQ:
    """test_core_edges' two cells (Q rows (0.5, 0.2) at x = 0 and (0.3, 0.1) at x = 10), no
    trial started."""
    return TDAVQ.from_arrays(LearnerConfig(**{**HAND, **kw}), np.array([[0.0], [10.0]]), Q.copy())


# -- messages, exactly ------------------------------------------------------------------------
def test_from_arrays_refuses_with_its_messages():
    cfg = LearnerConfig(**HAND)
    with pytest.raises(ValueError, match=r"^codewords must have shape \(m, 1\), got \(2,\)$"):
        TDAVQ.from_arrays(cfg, np.array([0.0, 1.0]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"^q must have shape \(2, 2\), got \(2, 3\)$"):
        TDAVQ.from_arrays(cfg, np.zeros((2, 1)), np.zeros((2, 3)))
    for cw, q in ((np.array([[np.inf], [1.0]]), np.zeros((2, 2))),
                  (np.array([[0.0], [1.0]]), np.array([[0.0, np.nan], [0.0, 0.0]]))):  # fmt: skip
        with pytest.raises(ValueError, match=r"^codewords and q must be finite$"):
            TDAVQ.from_arrays(cfg, cw, q)


def test_state_messages_and_the_state_limit_boundary():
    a = TDAVQ(LearnerConfig(**{**HAND, "dim": 2, "state_limit": 100.0}))
    with pytest.raises(ValueError, match=r"^state must be a vector of numbers, got 'ab'$"):
        a.start_trial("ab")
    with pytest.raises(ValueError, match=r"^state must have shape \(2,\), got \(2, 1\)$"):
        a.start_trial([[1.0], [2.0]])
    with pytest.raises(ValueError, match=r"^state must have shape \(2,\), got \(3,\)$"):
        a.start_trial(np.zeros(3))
    with pytest.raises(ValueError, match=r"^state must be finite, got \[nan, 0.0\]$"):
        a.start_trial([float("nan"), 0.0])
    # exactly at +-state_limit is inside; component 1 beyond it is the one named
    a.start_trial(np.array([100.0, -100.0]))
    with pytest.raises(ValueError, match=r"^state component 1 = 100.5 is out of range"):
        a.start_trial(np.array([100.0, 100.5]))
    with pytest.raises(ValueError, match=r"^state component 0 = -100.5 is out of range"):
        a.start_trial(np.array([-100.5, 0.0]))
    # a finite state whose sum overflows is out of range, not "not finite"
    big = TDAVQ(LearnerConfig(**{**HAND, "dim": 2}))
    with pytest.raises(ValueError, match=r"^state component 0 = 1e\+308 is out of range"):
        big.start_trial(np.array([1e308, 1e308]))
    # an integer array takes the general path and gives the float state
    g = TDAVQ(LearnerConfig(**{**HAND, "dim": 2}))
    g.start_trial(np.array([3, 4]))
    np.testing.assert_array_equal(g.codewords, [[3.0, 4.0]])


def test_step_and_merge_messages():
    a = _two_cells()
    with pytest.raises(RuntimeError, match=r"^step\(\) called outside a trial: call start_trial"):
        a.step(0.0, [0.0])
    a.start_trial([0.0])
    assert a.c_t == 0  # a trial open in cell 0 (index 0, not just "> 0") still refuses merging
    with pytest.raises(RuntimeError, match=r"^merge\(\) during a trial: merge between trials"):
        a.merge()


def test_grid_messages_and_scale():
    cfg = LearnerConfig(**{**HAND, "dim": 2, "scale": [2.0, 0.5]})
    with pytest.raises(ValueError, match=r"^grid low must have 2 entries, got \(3,\)$"):
        GridLearner(cfg, [0, 0, 0], [1, 1, 1], [1, 1, 1])
    g = GridLearner(cfg, low=[-4.0, 1.0], high=[4.0, 3.0], cell=[2.0, 0.5])
    # scaled: low (-2, 2), high (2, 6), cell (1, 1) -> 4 x 4 cells
    assert g.grid.shape == (4, 4)
    np.testing.assert_allclose(g.grid.low, [-2.0, 2.0])
    # (0.5, 2.2) scaled (0.25, 4.4): cell (2, 2) -> 2 * 4 + 2 = 10
    assert g.cell_of([0.5, 2.2]) == 10
    ug = UniformGrid(np.array([1.0, -3.0]), np.array([4.0, 1.0]), np.array([1.0, 2.0]))
    assert ug.shape == (3, 2) and ug.m == 6  # ceil(3 / 1) x ceil(4 / 2)


def test_from_arrays_codewords_are_in_the_states_units():
    cfg = LearnerConfig(**{**HAND, "scale": [4.0]})
    a = TDAVQ.from_arrays(cfg, np.array([[0.0], [8.0]]), np.zeros((2, 2)))
    np.testing.assert_allclose(a.codewords, [[0.0], [8.0]])
    np.testing.assert_allclose(a.codebook.codewords, [[0.0], [2.0]])  # scaled by 1/4
    assert a.cell_of([5.0]) == 1 and a.cell_of([3.0]) == 0


# -- the RNG and the greedy rule --------------------------------------------------------------
def test_greedy_with_a_unique_best_draws_nothing_and_ties_draw_both():
    a = _two_cells(tie_break="random")
    a.start_trial([0.0])
    before = a.rng.bit_generator.state
    assert [a._policy(0) for _ in range(20)] == [0] * 20  # 0.5 > 0.2, epsilon 0
    assert a.rng.bit_generator.state == before
    a._q[1] = [0.3, 0.3]
    picks = [a._policy(1) for _ in range(200)]
    assert set(picks) == {0, 1} and 60 < picks.count(0) < 140
    f = _two_cells(tie_break="first")
    f._q[1] = [0.3, 0.3]
    assert {f._policy(1) for _ in range(50)} == {0}


def test_greedy_decisions_in_every_branch_read_the_right_cell():
    """At epsilon 0 every branch of step() that re-decides reads Q of the current cell: a hold
    keeps u, redraw and self_td pick the cell's best, persistence none re-decides each step."""
    for rule, expect in (("hold", 0), ("redraw", 1)):
        a = _two_cells(bump_rule=rule)
        a.start_trial([0.0])
        a.u_t = 0
        a._q[0] = [0.1, 0.9]  # now action 1 is best in cell 0
        assert a.step(0.0, [0.0], bumped=True) == expect
    n = _two_cells(persistence="none")
    n.start_trial([0.0])
    n._q[0] = [0.1, 0.9]
    assert n.step(0.0, [0.1]) == 1  # same cell, no bump: re-decided greedily


def test_visits_count_every_entry():
    a = _two_cells()
    a.start_trial([0.0])
    for x in (9.0, 1.0, 9.0, 1.0, 9.0):  # 0 -> 1 -> 0 -> 1 -> 0 -> 1
        a.step(0.0, [x])
    np.testing.assert_array_equal(a.visits, [3, 3])


def test_td_error_reading_of_the_append_test():
    """chi_signal td_error: acc = accReward + gamma * max Q(c_t) - Q(c_t, u_t). In cell 0 with
    Q = (0.5, 0.2), u = 1 and accReward = 0.4: 0.4 + 0.9 * 0.5 - 0.2 = 0.65."""
    for chi, appended in ((0.64, True), (0.66, False)):
        a = _two_cells(chi_signal="td_error", chi=chi, delta=0.05)
        a.start_trial([0.0])
        a.u_t = 1
        a.step(0.4, [1.0])  # inside cell 0, 1.0 from its codeword (> delta)
        assert (a.n_cells == 3) is appended, chi


def test_signed_chi_boundary_is_strict_too():
    for g, cells in ((0.5, 2), (0.5000001, 3), (-0.9, 2)):  # signed: a negative sum never appends
        a = _two_cells(chi=0.5, delta=0.05, chi_test="signed")
        a.start_trial([0.0])
        a.step(g, [1.0])
        assert a.n_cells == cells, g


def test_chi_boundary_is_strict():
    # accumulated signal exactly chi: "acc > chi" appends nothing; a hair more appends
    for g, cells in ((0.5, 2), (0.5000001, 3)):
        a = _two_cells(chi=0.5, delta=0.05)
        a.start_trial([0.0])
        a.step(g, [1.0])
        assert a.n_cells == cells, g


# -- merging ----------------------------------------------------------------------------------
def test_merged_traces_are_averaged_and_visits_added():
    cfg = LearnerConfig(**{**HAND, "rho": 10.0, "trace_reset": "never"})
    a = TDAVQ.from_arrays(cfg, np.array([[0.0], [1.0], [50.0]]), np.zeros((3, 2)))
    a.start_trial([0.0])
    a.u_t = 0
    a.step(0.0, [1.0])  # 0 -> 1: zeta(0, 0) = 1, decayed to 0.45
    a.u_t = 1
    a.step(0.0, [50.0])  # 1 -> 2: zeta(1, 1) = 1 -> 0.45, zeta(0, 0) -> 0.2025
    a.end_trial()
    z = a.eligibility
    np.testing.assert_allclose(z[:2], [[0.2025, 0.0], [0.0, 0.45]])
    v = a.visits  # [1, 1, 1]
    before, after = a.merge()  # 0 and 1 are mutual nearest neighbours, Q profiles equal
    assert (before, after) == (3, 2) and a.merges == 1
    i = int(np.argmin(np.abs(a.codewords[:, 0] - 0.5)))
    np.testing.assert_allclose(a.codewords[i], [0.5])
    np.testing.assert_allclose(a.eligibility[i], [0.10125, 0.225])  # the pair's mean
    assert a.visits[i] == v[0] + v[1] == 2
    # the merge counter adds up over merges: 3 -> 2 here, then 2 -> 1
    a2 = TDAVQ.from_arrays(cfg, a.codewords * 0 + [[0.0], [2.0]], np.zeros((2, 2)))
    a2.merges = a.merges
    a2.merge()
    assert a2.merges == 2


def test_repeated_merge_order_merges_until_nothing_is_left_to_merge():
    """merge_order sequential: pass after pass until nothing merges; snapshot: one pass. Four
    equal-profile codewords at 0, 1, 10, 11: the first pass merges (0,1) and (10,11); only
    passes after it merge 0.5 and 10.5."""
    cw = np.array([[0.0], [1.0], [10.0], [11.0]])
    for order, cells in (("snapshot", 2), ("sequential", 1)):
        a = TDAVQ.from_arrays(LearnerConfig(**{**HAND, "rho": 1.0, "merge_order": order}), cw,
                              np.zeros((4, 2)))  # fmt: skip
        assert a.merge() == (4, cells), order


# -- the codebook ---------------------------------------------------------------------------
def test_codebook_hints_and_growth_agree_with_brute_force():
    rng = np.random.default_rng(4)
    cb = Codebook(3, capacity=2)  # grows several times
    pts = rng.normal(size=(40, 3))
    for p in pts:
        cb.append(p)
    assert cb.m == 40
    np.testing.assert_array_equal(cb.codewords, pts)
    for x in rng.normal(size=(400, 3)) * 1.5:
        brute = int(np.argmin(((pts - x) ** 2).sum(axis=1)))
        for hint in (-1, 0, brute, int(rng.integers(40))):
            assert cb.nearest(x, hint) == brute
    # by hand, 1-D: codewords 1 then 0; the shortcut radius of each is 0.5, so x = 0.4 hinted
    # at codeword 0 (at 1, 0.6 away) must still find codeword 1 (at 0, 0.4 away)
    small = Codebook(1)
    small.append([1.0])
    small.append([0.0])
    assert small.nearest([0.4], 0) == 1 and small.nearest([0.6], 1) == 0
    assert small.nearest([0.8], 0) == 0 and small.nearest([0.2], 1) == 1
    # hinted at c_i, points on the way to its nearest neighbour c_j: c_i answers only up to
    # half way (the hint's shortcut radius is half the distance to the nearest codeword)
    d2 = ((pts[:, None] - pts[None]) ** 2).sum(axis=2)
    np.fill_diagonal(d2, np.inf)
    for i in range(40):
        j = int(np.argmin(d2[i]))
        for t in (0.3, 0.45, 0.49, 0.51, 0.55, 0.6, 0.7):
            x = pts[i] + t * (pts[j] - pts[i])
            brute = int(np.argmin(((pts - x) ** 2).sum(axis=1)))
            assert cb.nearest(x, i) == brute, (i, j, t)


def test_the_nearest_codeword_is_the_in_order_argmin_with_ties_to_the_lowest_index():
    """Eq. 6, ties to the lowest index, on values that round: codewords of mixed magnitudes
    and queries halfway between two of them (ties up to rounding) or near one, in 2, 5 and 9
    dimensions. The expected index is the argmin of the squared differences summed in order
    in plain Python. The norm identity ||c||^2 - 2 c.x (one BLAS product, the rule before
    2026-12-18) missed it in 34 of these 3000 queries; on the peg it broke an exact tie
    (distance 1.0 to codewords 53 and 54) towards 54."""
    for dim in (2, 5, 9):
        rng = np.random.default_rng(dim)
        for _ in range(20):
            m = int(rng.integers(2, 200))
            cw = rng.normal(size=(m, dim)) * 10.0 ** rng.uniform(-3, 3, size=dim)
            cb = Codebook(dim, capacity=1)
            for p in cw:
                cb.append(p)
            rows = cw.tolist()
            for _ in range(50):
                i, j = rng.integers(m, size=2)
                x = (cw[i] + cw[j]) / 2 if rng.random() < 0.5 else cw[i] + rng.normal(size=dim)
                xs = x.tolist()
                d2 = [sum((a - b) * (a - b) for a, b in zip(xs, c)) for c in rows]
                assert cb.nearest(xs) == d2.index(min(d2)), (dim, m)
                assert cb._dist2_all(xs).tolist() == d2


def _in_order_argmin(rows: list[list[float]], xs: list[float]) -> int:
    d2 = [sum((a - b) * (a - b) for a, b in zip(xs, c)) for c in rows]
    return d2.index(min(d2))


def test_the_neighbour_shortcut_finds_a_tie_at_exactly_twice_the_hints_distance():
    """By hand, 1-D: c0 = 2, c1 = 0 (the hint), c2 = 10. x = 1 is 1 from both c0 and c1; its
    distance to the hint is not inside c1's shortcut ball (half of 2, squared: 1, not < 1), so
    the neighbours of c1 within 2 |x - c1| = 2 are checked: c0 at exactly 2, a tie that goes to
    the lower index. A smaller radius, a strict radius test or ties to the higher index answer
    1."""
    cb = Codebook(1)
    for v in (2.0, 0.0, 10.0):
        cb.append([v])
    assert cb.nearest([1.0], 1) == 0
    assert cb.nearest([1.0], 0) == 0  # from the other side, c1 ties and is higher
    assert cb.nearest([0.9], 1) == 1 and cb.nearest([1.1], 1) == 0


def test_the_neighbour_shortcut_searches_all_when_the_hints_list_ends_inside_its_radius(
    monkeypatch,
):
    """By hand, 1-D, three neighbours kept: c0 = 0 (the hint) keeps -1, -1.1 and -1.2, not
    1.5. x = 0.9 is 0.9 from c0, so every kept neighbour lies within 2 * 0.9 of it and the
    list ends inside the radius: 1.5 (0.6 from x, the nearest) may lie beyond it, and the whole
    codebook is searched. Checking only the kept ones answers c0."""
    from tdavq_ros.core import quantizer

    monkeypatch.setattr(quantizer, "NEIGHBOURS", 3)
    cb = Codebook(1)
    for v in (0.0, -1.0, -1.1, -1.2, 1.5):
        cb.append([v])
    assert cb.nearest([0.9], 0) == 4
    # x = -0.55: the radius (1.1) ends inside the list, whose first two are checked: c1
    assert cb.nearest([-0.55], 0) == 1


def test_hinted_searches_match_the_in_order_argmin_everywhere(monkeypatch):
    """Every hint, queries near ties (half way between two codewords), on top of a codeword,
    and between clusters; duplicated codewords; lists cut short (NEIGHBOURS 3: the nearest lies
    beyond a hint's kept neighbours) and long ones; a codebook grown by appends, replaced
    whole, and grown in place as the fast path's kernel does. Expected: the plain-Python
    in-order argmin, ties to the lowest index."""
    from tdavq_ros.core import quantizer

    for keep in (3, quantizer.NEIGHBOURS):
        monkeypatch.setattr(quantizer, "NEIGHBOURS", keep)
        for dim in (1, 2, 3, 5):
            rng = np.random.default_rng(10 * dim + keep)
            cw = np.concatenate(
                [rng.normal(size=(30, dim)), 5.0 + 0.01 * rng.normal(size=(12, dim))]
            )
            cw[7] = cw[3]  # a duplicate: 3 answers, never 7
            rows = cw.tolist()
            grown, whole = Codebook(dim, capacity=2), Codebook(dim)
            for p in cw:
                grown.append(p)
            whole.replace_all(cw)
            queries = [(cw[i] + cw[j]) / 2 for i, j in rng.integers(len(cw), size=(60, 2))]
            queries += [cw[i] + 1e-9 * rng.normal(size=dim) for i in range(len(cw))]
            queries += [2.5 + rng.normal(size=dim) for _ in range(40)]
            for x in queries:
                xs = x.tolist()
                want = _in_order_argmin(rows, xs)
                for h in range(len(cw)):
                    assert grown.nearest(xs, h) == want, (keep, dim, h)
                    assert whole.nearest(x, h) == want, (keep, dim, h)
            # a merge replaces the codewords whole, here as many again in another order
            grown.replace_all(cw[::-1])
            for x in queries[::5]:
                for h in (0, 9, len(cw) - 1):
                    assert grown.nearest(x, h) == _in_order_argmin(rows[::-1], x.tolist())
            # the kernel grows a codebook in its own storage and hands back m (td_runs)
            kernel = Codebook(dim, capacity=len(cw))
            for p in cw[:20]:
                kernel.append(p)
            assert kernel.nearest(queries[0], 0) == _in_order_argmin(rows[:20], queries[0].tolist())
            kernel._c[20:] = cw[20:]
            kernel._rows.extend(rows[20:])
            kernel.m = len(cw)
            kernel._half2l = whole._half2[: len(cw)].tolist()
            kernel._refresh_views()
            for x in queries:
                for h in (0, 21, len(cw) - 1):
                    assert kernel.nearest(x, h) == _in_order_argmin(rows, x.tolist())


def test_a_codebook_keeps_its_codewords_in_storage_it_is_handed():
    """set_storage (the fast path hands back arrays its kernel grew): the same codewords, the
    same answers, and appends after it land in the new storage."""
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(10, 3))
    cb, ref = Codebook(3, capacity=10), Codebook(3, capacity=10)
    for p in pts:
        cb.append(p)
        ref.append(p)
    c = np.zeros((20, 3))
    c[:10] = cb._c[:10]
    half2 = np.full(20, np.inf)
    half2[:10] = cb._half2[:10]
    cb.set_storage(c, half2)
    assert cb._c is c and cb._half2 is half2 and cb.m == 10
    more = rng.normal(size=(15, 3))
    for p in more:
        assert cb.append(p) == ref.append(p)
    np.testing.assert_array_equal(cb.codewords, ref.codewords)
    np.testing.assert_array_equal(cb._half2[:25], ref._half2[:25])
    for x in rng.normal(size=(50, 3)):
        assert cb.nearest(x) == ref.nearest(x) == int(np.argmin(((cb.codewords - x) ** 2).sum(1)))


# -- checkpoints ----------------------------------------------------------------------------
def test_checkpoint_files_and_their_messages(tmp_path):
    a = _two_cells()
    p = save(a, tmp_path / "a" / "b" / "ck")  # nested folders made, .npz appended
    assert p == tmp_path / "a" / "b" / "ck.npz" and p.is_file()
    assert read_extra(p) == {}  # no extra saved
    save(a, p, extra={"seed": 3})
    assert read_extra(p) == {"seed": 3}
    with pytest.raises(CheckpointError, match=r"^checkpoint .*nope.npz: no such file$"):
        load(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match=r"^checkpoint .*bad.npz: not a readable .npz file"):
        read_extra(bad)


def test_checkpoints_never_unpickle(tmp_path):
    """An object array in a checkpoint is refused, not unpickled (a checkpoint from elsewhere
    must not run code): both the loader and read_extra."""
    a = _two_cells()
    p = save(a, tmp_path / "ck.npz")
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["extra"] = np.array([{"x": 1}], dtype=object)
    evil = write(arrays, tmp_path / "evil.npz")
    with pytest.raises(CheckpointError, match=r"not a readable \.npz file"):
        read_extra(evil)
    arrays = {k: v for k, v in arrays.items() if k != "extra"}
    arrays["q"] = np.array([object()] * 4, dtype=object).reshape(2, 2)
    with pytest.raises(CheckpointError, match=r"not a readable \.npz file"):
        load(write(arrays, tmp_path / "evil2.npz"))


def test_config_from_dict_names_an_extra_key_and_takes_scale_as_a_tuple():
    with pytest.raises(ValueError, match=r"^unknown learner option\(s\): extra$"):
        LearnerConfig.from_dict({**HAND, "extra": 5})
    assert LearnerConfig.from_dict({**HAND, "scale": [2.0]}).scale == (2.0,)
    assert LearnerConfig.from_dict({**HAND, "scale": None}).scale == (1.0,)  # default: 1s


# -- an independent Fig. 3 ------------------------------------------------------------------
def test_grid_learner_follows_a_plain_fig3_written_here():
    """A plain TD(lambda) of Fig. 3 over a 6 x 6 grid, written from the paper (true traces,
    dense updates, hold / self_td / cell change / terminal), driven beside the learner with
    the same observations at epsilon 0: the same action on every step and the same Q. Reading
    a stale Q anywhere inside the learner (not through ``q``) changes its actions."""
    cfg = LearnerConfig(**{**HAND, "dim": 2, "n_actions": 3, "gamma": 0.8, "lam": 0.7})
    g = GridLearner(cfg, low=[0.0, 0.0], high=[6.0, 6.0], cell=[1.0, 1.0])
    q = np.zeros((36, 3))
    rng = np.random.default_rng(7)

    def cell(x):
        i, j = (min(max(int(np.floor(v)), 0), 5) for v in x)
        return 6 * i + j

    def greedy(c):
        return int(np.argmax(q[c]))  # ties: the first

    for _trial in range(30):
        z = np.zeros_like(q)
        x = rng.uniform(0, 6, 2)
        c = cell(x)
        u = greedy(c)
        acc = 0.0
        assert g.start_trial(x) == u
        for t in range(60):
            x1 = np.clip(x + rng.normal(0, 0.6, 2), 0, 5.999)
            r = float(rng.normal())
            bumped = bool(rng.random() < 0.15)
            terminal = t == 59 and _trial % 3 == 0
            c1 = cell(x1)

            def td(tau):
                z[c, u] += 1.0
                q[:] += cfg.alpha * tau * z
                z[:] *= cfg.gamma * cfg.lam

            if terminal:
                td(acc + r - q[c, u])
                u1 = -1
            elif c1 == c:
                acc += r
                if bumped:
                    u1 = greedy(c)
                    td(acc + cfg.gamma * q[c, u1] - q[c, u])
                    acc = 0.0
                else:
                    u1 = u
            else:
                u1 = greedy(c1)
                td(acc + r + cfg.gamma * q[c1, u1] - q[c, u])
                acc = 0.0
            assert g.step(r, x1, terminal=terminal, bumped=bumped) == u1, (_trial, t)
            if terminal:
                break
            x, c, u = x1, c1, u1
        g.end_trial()
    np.testing.assert_allclose(g.q, q, rtol=1e-12, atol=1e-12)


def test_renormalised_traces_keep_fig3s_values():
    """gamma * lambda = 0.01: the stored traces' common factor passes 1e-100 after 50 updates,
    so 400 updates renormalise it several times; Q still follows true traces (trace_reset
    never, so nothing is cleared between)."""
    cfg = LearnerConfig(**{**HAND, "gamma": 0.1, "lam": 0.1, "trace_reset": "never"})
    a = TDAVQ.from_arrays(cfg, np.array([[0.0], [10.0]]), np.zeros((2, 2)))
    q, z = np.zeros((2, 2)), np.zeros((2, 2))
    a.start_trial([0.0])
    renorms, x = 0, 0.0
    for t in range(400):
        c, u = a.c_t, a.u_t
        x = 10.0 - x  # always a cell change
        c1 = 1 - c
        r = 1.0 if t % 5 == 0 else -0.3
        zs = a._zs
        u1 = a.step(r, [x])
        renorms += a._zs > zs
        z[c, u] += 1.0
        q += cfg.alpha * (r + cfg.gamma * q[c1, u1] - q[c, u]) * z
        z *= cfg.gamma * cfg.lam
    assert renorms >= 5
    np.testing.assert_allclose(a.q, q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.eligibility, z, rtol=1e-9, atol=1e-300)


@pytest.mark.parametrize("keep", [False, True])
def test_a_relocation_learns_nothing_and_clears_or_keeps_the_traces(keep):
    """Cell 0, a step into cell 1 (a TD update and a trace on (0, u)), then the pose jumps
    back to cell 0 (relocate: no update, the reward gathered dropped), then a step into cell 1
    with reward 1. By hand, with accumulating traces: the jump changes no Q; the last update's
    delta reaches (0, u) of before the jump only when the traces are kept."""
    cfg = LearnerConfig(**{**HAND, "trace_reset": "never"})
    a = TDAVQ.from_arrays(cfg, np.array([[0.0], [10.0]]), Q.copy())
    q, z = Q.copy(), np.zeros((2, 2))
    c, u = 0, a.start_trial([0.0])

    def step(r: float, x: float, c1: int) -> int:
        nonlocal c, u
        u1 = a.step(r, [x])
        z[c, u] += 1.0
        q[:] += cfg.alpha * (r + cfg.gamma * q[c1, u1] - q[c, u]) * z
        z[:] *= cfg.gamma * cfg.lam
        c, u = c1, u1
        return u1

    step(0.0, 10.0, 1)
    before = a.q.copy()
    u = a.relocate([0.0], keep_traces=keep)
    c = 0
    np.testing.assert_array_equal(a.q, before)  # nothing learnt from the jump
    if not keep:
        z[:] = 0.0
    np.testing.assert_allclose(a.eligibility, z, rtol=1e-12, atol=1e-15)
    assert u == int(np.argmax(q[0]))  # greedy in the cell it jumped to
    step(1.0, 10.0, 1)
    np.testing.assert_allclose(a.q, q, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.eligibility, z, rtol=1e-12, atol=1e-15)


def test_greedy_first_actions_and_visit_counts_at_each_start():
    a = _two_cells()
    a._q[1] = [0.1, 0.3]  # cell 1's best is action 1
    for k in range(1, 4):
        assert a.start_trial([10.0]) == 1
        a.end_trial()
        assert a.visits[1] == k and a.in_trial is False
    with pytest.raises(RuntimeError, match=r"^step\(\) called outside a trial"):
        a.step(0.0, [10.0])
    a.start_trial([0.0])
    assert a.step(0.0, [9.0]) == 1  # a cell change decides greedily in the new cell


def test_discounted_chi_signal_by_hand():
    """chi_signal discounted: g = 1 on three steps inside a cell reads 1 + 0.9 + 0.81 = 2.71."""
    for chi, cells in ((2.70, 3), (2.72, 2)):
        a = _two_cells(chi_signal="discounted", chi=chi, delta=0.05)
        a.start_trial([0.0])
        for x in (0.2, 0.3, 0.4):
            a.step(1.0, [x])
        assert a.n_cells == cells, chi
        if cells == 2:  # nothing appended: the reading is still there
            assert a.acc_discounted == pytest.approx(2.71)


def test_a_2d_array_state_is_refused_by_shape():
    a = TDAVQ(LearnerConfig(**{**HAND, "dim": 2}))
    with pytest.raises(ValueError, match=r"^state must have shape \(2,\), got \(2, 1\)$"):
        a.start_trial(np.array([[1.0], [2.0]]))
    b = TDAVQ(LearnerConfig(**{**HAND, "epsilon_start": 0.9, "epsilon_decay_trials": 10}))
    assert b.epsilon == 0.9  # trial 0's, before any trial starts


@pytest.mark.parametrize(
    "name, bad, text",
    [
        ("alpha", 1.5, "alpha must be in (0.0, 1.0], got 1.5"),
        ("alpha", 0.0, "alpha must be in (0.0, 1.0], got 0.0"),
        ("gamma", 0.0, "gamma must be in (0.0, 1.0], got 0.0"),
        ("lam", 1.5, "lam must be in [0.0, 1.0], got 1.5"),
        ("epsilon_end", 1.5, "epsilon_end must be in [0.0, 1.0], got 1.5"),
        ("state_limit", 0.5, None),
        ("epsilon_decay_trials", 0, None),
        ("scale", (0.0,), "scale entries must be > 0.0, got [0.0]"),
        ("scale", (float("inf"),), "scale must be a list of finite numbers, got (inf,)"),
    ],
)
def test_config_ranges_refuse_and_their_edges_pass(name, bad, text):
    import re

    if name == "state_limit":  # any positive limit is fine: 0.5 passes, 0 does not
        LearnerConfig(**{**HAND, name: bad})
        with pytest.raises(ValueError, match=r"^state_limit must be > 0.0, got 0.0$"):
            LearnerConfig(**{**HAND, name: 0.0})
        return
    if name == "epsilon_decay_trials":  # 1 trial is the shortest decay
        LearnerConfig(**{**HAND, name: 1})
    with pytest.raises(ValueError, match=None if text is None else f"^{re.escape(text)}$"):
        LearnerConfig(**{**HAND, name: bad})


def test_two_unknown_options_are_both_named():
    with pytest.raises(ValueError, match=r"^unknown learner option\(s\): chii, rhoo$"):
        LearnerConfig.from_dict({**HAND, "rhoo": 1, "chii": 2})


def test_checkpoint_temp_file_is_hidden_beside_the_target(tmp_path, monkeypatch):
    import os

    seen = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda src, dst: seen.append((src, dst)) or real(src, dst))
    p = save(_two_cells(), tmp_path / "run" / "ck.npz")
    ((src, dst),) = seen
    src = os.fspath(src)
    assert os.path.dirname(src) == str(tmp_path / "run") and os.fspath(dst) == str(p)
    name = os.path.basename(src)
    assert name.startswith(".ck.npz.") and name.endswith(".tmp")


def test_numpy_numbers_in_extra_and_state_round_trip(tmp_path):
    a = _two_cells()
    a.trial = np.int64(7)  # a counter set from a numpy computation
    extra = {"n": np.int64(3), "x": np.float64(0.5), "y": np.float32(0.25), "v": np.ones(2)}
    p = save(a, tmp_path / "ck.npz", extra=extra)
    assert read_extra(p) == {"n": 3, "x": 0.5, "y": 0.25, "v": [1.0, 1.0]}
    assert load(p).trial == 7
    with pytest.raises(TypeError, match=r"^cannot store object in a checkpoint$"):
        save(a, tmp_path / "bad.npz", extra={"o": object()})


def test_a_checkpoint_without_the_later_fields_loads_their_defaults(tmp_path):
    """Checkpoints written before acc_discounted, disc_pow and the ez-greedy run existed load
    with their neutral values."""
    import json

    a = _two_cells()
    a.acc_discounted, a.disc_pow, a.ez_u, a.ez_until = 1.5, 0.25, 1, 9
    p = save(a, tmp_path / "ck.npz")
    with np.load(p) as z:
        arrays = {k: z[k] for k in z.files}
    state = json.loads(str(arrays["state"]))
    for k in ("acc_discounted", "disc_pow", "ez_u", "ez_until"):
        del state[k]
    arrays["state"] = np.array(json.dumps(state))
    b = load(write(arrays, tmp_path / "old.npz"))
    assert (b.acc_discounted, b.disc_pow, b.ez_u, b.ez_until) == (0.0, 1.0, -1, 0)
    c = load(p)
    assert (c.acc_discounted, c.disc_pow, c.ez_u, c.ez_until) == (1.5, 0.25, 1, 9)


def test_sequential_merging_differs_from_repeated_snapshots_by_hand():
    """Codewords 0, 3, 9, 19 with Q 0.1, 0.3, 0.2, 0.1 (both actions), rho 0.1 (sum metric:
    a pair qualifies when 2 dq^2 <= 0.1). Every codeword's nearest neighbour qualifies.
    snapshot, one pass: (0, 3) -> 1.5 and (19, 9) -> 14, (3, 0) and (9, 3) already used.
    sequential: (0, 3) -> 1.5 (Q 0.2); then 9's nearest is 1.5 -> 5.25 (Q 0.2); then with 19
    (dq = 0.1) -> 12.125. Repeating snapshot passes instead would end at (1.5 + 14) / 2."""
    cw = np.array([[0.0], [3.0], [9.0], [19.0]])
    q = np.repeat(np.array([[0.1], [0.3], [0.2], [0.1]]), 2, axis=1)
    for order, expect in (("snapshot", [1.5, 14.0]), ("sequential", [12.125])):
        a = TDAVQ.from_arrays(LearnerConfig(**{**HAND, "rho": 0.1, "merge_order": order}), cw, q)
        a.merge()
        np.testing.assert_allclose(sorted(a.codewords[:, 0]), expect, err_msg=order)


def test_a_td_step_of_exactly_one_is_applied():
    # terminal TD with r = 2.5 in cell 0: tau = 2.5 - 0.5 = 2, alpha * tau * zeta = 1.0 exactly
    a = _two_cells(terminal_rule="td")
    a.start_trial([0.0])
    a.step(2.5, [0.0], terminal=True)
    assert a.q[0, 0] == 1.5


def test_a_new_codeword_starts_with_q_init_and_one_visit_and_needs_delta():
    """new_q init: the appended codeword gets q_init, not its parent's values; it is entered
    once. The append needs the state farther than delta (0.1) from the codeword: 0.08 is not."""
    a = _two_cells(chi=0.5, delta=0.1, q_init=0.0)
    a.start_trial([0.0])
    a._q[0] = [0.1, 0.4]  # the decision drawn for c_t at the append is its best: action 1
    a.step(1.0, [0.08])  # |acc| = 1 > chi, but 0.08 <= delta
    assert a.n_cells == 2
    assert a.step(1.0, [0.2]) == 1  # acc 2 > chi, 0.2 > delta: appended, entered
    assert a.n_cells == 3 and a.c_t == 2
    np.testing.assert_array_equal(a.q[2], [0.0, 0.0])
    assert a.visits[2] == 1


def test_grid_codewords_are_cell_centres_in_own_units():
    g = GridLearner(LearnerConfig(**{**HAND, "dim": 2}), low=[-4.0, 1.0], high=[4.0, 3.0],
                    cell=[2.0, 0.5])  # fmt: skip
    np.testing.assert_allclose(g.codewords[0], [-3.0, 1.25])
    np.testing.assert_allclose(g.codewords[-1], [3.0, 2.75])


def test_integer_options_refuse_booleans_and_schedules_by_hand():
    with pytest.raises(ValueError, match=r"^dim must be an integer >= 1, got True$"):
        LearnerConfig(**{**HAND, "dim": True})
    with pytest.raises(ValueError, match=r"^alpha must be a finite number, got True$"):
        LearnerConfig(**{**HAND, "alpha": True})
    sched = dict(epsilon_start=0.8, epsilon_end=0.2, epsilon_decay_trials=4)
    c = LearnerConfig(**{**HAND, **sched, "epsilon_schedule": "constant"})
    assert [c.epsilon(t) for t in (0, 2, 9)] == [0.8, 0.8, 0.8]
    e = LearnerConfig(**{**HAND, **sched, "epsilon_schedule": "exponential"})
    # 0.8 * (0.2 / 0.8) ** (t / 4): t = 2 -> 0.8 * 0.5 = 0.4; from t = 4 on, 0.2
    assert e.epsilon(0) == pytest.approx(0.8) and e.epsilon(2) == pytest.approx(0.4)
    assert e.epsilon(4) == pytest.approx(0.2) and e.epsilon(10) == pytest.approx(0.2)
    # a start at the floor stays there
    f = LearnerConfig(**{**HAND, "epsilon_start": 0.2, "epsilon_end": 0.2,
                         "epsilon_schedule": "exponential"})  # fmt: skip
    assert f.epsilon(3) == 0.2


def test_greedy_action_and_scale_state_without_learning():
    a = _two_cells(scale=[2.0])
    assert TDAVQ(LearnerConfig(**HAND)).greedy_action([3.0]) == 0  # no cells yet: action 0
    a._q[1] = [0.1, 0.4]
    # scaled by 1/2: codewords at 0 and 5; x = 4 -> 2 (codeword 0), x = 18 -> 9 (codeword 1)
    assert a.greedy_action([4.0]) == 0  # Q(0) = (0.5, 0.2)
    a._q[0] = [0.2, 0.5]
    assert a.greedy_action([4.0]) == 1  # cell 0 is a cell like any other
    assert a.greedy_action([18.0]) == 1  # Q(1) = (0.1, 0.4)
    a._q[1] = [0.3, 0.3]
    assert {a.greedy_action([18.0]) for _ in range(10)} == {0}  # ties: the lowest action
    before = a.rng.bit_generator.state
    assert a.trial == 0 and a.td_updates == 0 and a.rng.bit_generator.state == before
    np.testing.assert_allclose(a.scale_state([3.0]), [1.5])
    with pytest.raises(ValueError, match=r"^state must have shape \(1,\), got \(2,\)$"):
        a.scale_state([1.0, 2.0])
    t = TileSarsa(LearnerConfig(dim=1, n_actions=3), low=[0.0], high=[4.0], tile=[1.0])
    f = t._features(np.array([2.5]))
    t.w[f] = [0.0, 0.0, 0.0]
    t.w[f, 1] = 0.2
    assert t.greedy_action(np.array([2.5])) == 1
    assert t.greedy_action(np.array([0.5])) == 0  # all equal: the lowest action
