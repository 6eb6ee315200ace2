"""Edges the mutation run found untested: Fig. 3's updates with non-zero values on both sides,
every way a checkpoint can be bad (with its exact message), and the uniform grid's checks.

Every expected number is worked out by hand in the comment beside it.
"""

import json

import numpy as np
import pytest

from tdavq_ros.core import TDAVQ, CheckpointError, GridLearner, LearnerConfig, load, save
from tdavq_ros.core.quantizer import UniformGrid

HAND = dict(
    dim=1, n_actions=2, chi=1e9, delta=0.1, alpha=0.5, gamma=0.9, lam=0.5, epsilon_start=0.0,
    epsilon_end=0.0, tie_break="first", bump_rule="self_td",
)  # fmt: skip
Q = np.array([[0.5, 0.2], [0.3, 0.1]])  # cell 0 at x = 0, cell 1 at x = 10


def _agent(**kw) -> TDAVQ:
    a = TDAVQ.from_arrays(LearnerConfig(**{**HAND, **kw}), np.array([[0.0], [10.0]]), Q.copy())
    assert a.start_trial([0.0]) == 0  # greedy in cell 0: Q(0, 0) = 0.5 > 0.2
    return a


def test_cell_change_with_values_on_both_sides():
    a = _agent()
    # into cell 1 with g = 0.1: u' = 0 (0.3 > 0.1); tau = 0.1 + 0.9 * 0.3 - 0.5 = -0.13
    # Q(0, 0) += 0.5 * -0.13 = 0.435; the trace of (0, 0) decays to 0.45
    assert a.step(0.1, [9.0]) == 0
    np.testing.assert_allclose(a.q, [[0.435, 0.2], [0.3, 0.1]])
    np.testing.assert_allclose(a.eligibility, [[0.45, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(a.visits, [1, 1])
    assert a.c_t == 1 and a.in_trial is True


def test_self_td_bump_with_values():
    a = _agent()
    # a bump in cell 0 with g = -0.5: u' = 0; tau = -0.5 + 0.9 * 0.5 - 0.5 = -0.55
    # Q(0, 0) = 0.5 + 0.5 * -0.55 = 0.225; accReward back to 0; no visit (same cell)
    assert a.step(-0.5, [0.0], bumped=True) == 0
    np.testing.assert_allclose(a.q[0], [0.225, 0.2])
    assert a.acc_reward == 0.0 and a.td_updates == 1
    np.testing.assert_array_equal(a.visits, [1, 0])
    # again: u' = 0 (0.225 > 0.2); zeta = 0.45 + 1 = 1.45; tau = -0.5 + 0.9 * 0.225 - 0.225
    # = -0.5225; Q(0, 0) = 0.225 + 0.5 * -0.5225 * 1.45 = -0.15381...; then action 1 wins
    assert a.step(-0.5, [0.0], bumped=True) == 0
    assert a.q[0, 0] == pytest.approx(0.225 - 0.5 * 0.5225 * 1.45)
    assert a.step(-0.5, [0.0], bumped=True) == 1


def test_self_td_reward_reading():
    # two quiet steps inside cell 0 with g = -0.1, then a bump with g = -0.5:
    # accumulated: r = -0.7; last: r = -0.5. tau = r + 0.9 * 0.5 - 0.5
    for reading, r in (("accumulated", -0.7), ("last", -0.5)):
        a = _agent(td_reward=reading)
        a.step(-0.1, [0.01])
        a.step(-0.1, [0.02])
        a.step(-0.5, [0.02], bumped=True)
        assert a.q[0, 0] == pytest.approx(0.5 + 0.5 * (r + 0.9 * 0.5 - 0.5)), reading


def test_redraw_and_hold_bump_rules():
    # u_t forced to action 1 (the worse one): redraw picks the greedy 0, hold keeps 1
    for rule, expected in (("redraw", 0), ("hold", 1)):
        a = _agent(bump_rule=rule)
        a.set_action(1)
        assert a.step(-0.5, [0.0], bumped=True) == expected, rule
        assert a.td_updates == 0  # neither learns from a bump
        np.testing.assert_array_equal(a.q, Q)


def test_terminal_rules_with_a_value():
    # td: tau = accReward + g - Q(0, 0) = 1 - 0.5; Q(0, 0) = 0.75; the trial's learning ends
    a = _agent()
    assert a.step(1.0, [0.0], terminal=True) == -1
    assert a.q[0, 0] == pytest.approx(0.75) and a.in_trial is False
    # literal: a goal inside the current cell only feeds accReward (no update), still -1
    b = _agent(terminal_rule="literal")
    assert b.step(1.0, [0.0], terminal=True) == -1
    np.testing.assert_array_equal(b.q, Q)
    assert b.in_trial is False
    # literal, goal in another cell: the ordinary update, then the trial ends
    c = _agent(terminal_rule="literal")
    assert c.step(1.0, [9.0], terminal=True) == -1
    assert c.q[0, 0] == pytest.approx(0.5 + 0.5 * (1.0 + 0.9 * 0.3 - 0.5))
    assert c.in_trial is False and list(c.visits) == [1, 1]


# -- checkpoints: every refusal, with the message a user sees -------------------------------
def _saved(tmp_path):
    a = _agent()
    a.end_trial()
    p = tmp_path / "c.npz"
    save(a, p)
    with np.load(p) as z:
        return p, {k: z[k] for k in z.files}


def _refused(p, data, **changes) -> str:
    d = {**data, **changes}
    np.savez(p, **{k: v for k, v in d.items() if v is not None})
    with pytest.raises(CheckpointError) as e:
        load(p)
    return str(e.value)


def test_every_bad_checkpoint_is_refused_with_its_reason(tmp_path):
    p, d = _saved(tmp_path)
    pre = f"checkpoint {p}: "
    state = json.loads(str(d["state"]))

    def st(**kw):
        return np.array(json.dumps({**state, **kw}))

    assert _refused(p, d, q=None) == pre + "missing entry 'q' (not a tdavq checkpoint?)"
    assert _refused(p, d, config=np.array("{")).startswith(pre + "bad configuration: ")
    assert _refused(p, d, codewords=np.zeros((2, 3))) == pre + "codewords must have shape (m, 1)"
    assert _refused(p, d, codewords=np.zeros(2)) == pre + "codewords must have shape (m, 1)"
    assert _refused(p, d, codewords=np.zeros((3, 1))) == pre + "3 codewords but 2 rows of q"
    assert _refused(p, d, kind=np.array("foo")) == pre + "unknown learner kind 'foo'"
    msg = _refused(p, d, kind=np.array("grid"))  # a grid checkpoint without its grid spec
    assert msg.startswith(pre + "inconsistent contents: ")
    shapes = pre + "q/zeta/visits shapes (2, 2)/(2, 3)/(2,), expected (2, 2)"
    assert _refused(p, d, zeta=np.zeros((2, 3))) == shapes
    assert _refused(p, d, visits=np.zeros(3, dtype=np.int64)).endswith("/(3,), expected (2, 2)")
    bad = d["zeta"].copy()
    bad[1, 1] = np.nan  # q finite, zeta not
    assert _refused(p, d, zeta=bad) == pre + "q or zeta holds NaN or inf"
    s = dict(state)
    s.pop("trial")
    assert _refused(p, d, state=np.array(json.dumps(s))).startswith(pre + "bad state entry: ")
    for c, u in ((2, -1), (-2, -1), (-1, 2), (-1, -2)):
        assert _refused(p, d, state=st(c_t=c, u_t=u)) == (
            pre + f"open-trial cell {c} / action {u} out of range"
        )
    np.savez(p, **{**d, "state": st(c_t=1, u_t=1)})  # the last valid cell and action load
    assert (load(p).c_t, load(p).u_t) == (1, 1)
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(CheckpointError, match=r"not a readable \.npz file \(truncated or"):
        load(tmp_path / "junk.npz")


def test_one_cell_checkpoint_bounds_its_open_cell(tmp_path):
    a = TDAVQ(LearnerConfig(**HAND))
    a.start_trial([0.0])
    a.end_trial()
    p = tmp_path / "one.npz"
    save(a, p)
    with np.load(p) as z:
        d = {k: z[k] for k in z.files}
    state = json.loads(str(d["state"]))
    assert _refused(p, d, state=np.array(json.dumps({**state, "c_t": 1}))).endswith(
        "open-trial cell 1 / action -1 out of range"
    )


# -- the uniform grid -------------------------------------------------------------------------
def test_grid_checks_name_the_problem():
    with pytest.raises(ValueError, match=r"^grid low, high and cell must be 1-D and of equal len"):
        UniformGrid([[0.0, 0.0]], [[1.0, 1.0]], [[0.5, 0.5]])  # equal shapes, but 2-D
    with pytest.raises(ValueError, match=r"^grid low, high and cell must be 1-D and of equal len"):
        UniformGrid([0.0, 0.0], [1.0], [0.5, 0.5])
    with pytest.raises(
        ValueError, match=r"^grid high \[1\.0, 1\.0\] must exceed low \[0\.0, 1\.0\]$"
    ):
        UniformGrid([0.0, 1.0], [1.0, 1.0], [0.5, 0.5])  # equal on one axis
    with pytest.raises(
        ValueError, match=r"^grid cell sizes must be finite and > 0, got \[0\.5, 0\.0\]$"
    ):
        UniformGrid([0.0, 0.0], [1.0, 1.0], [0.5, 0.0])
    with pytest.raises(ValueError, match="finite"):
        UniformGrid([0.0, 0.0], [1.0, 1.0], [0.5, np.inf])


def test_grid_cells_clip_at_the_box():
    g = UniformGrid([0.0, 0.0], [2.0, 3.0], [1.0, 1.0])  # 2 x 3 cells, index = 3 i + j
    assert (g.m, g.shape) == (6, (2, 3))
    assert g.nearest([0.5, 0.5]) == 0 and g.nearest([1.5, 2.5]) == 5
    assert g.nearest([99.0, 99.0]) == 5 and g.nearest([-5.0, -5.0]) == 0  # clipped
    assert g.nearest([1.5, -1.0]) == 3 and g.nearest([-1.0, 2.9]) == 2
    np.testing.assert_allclose(g.centres()[[0, 5]], [[0.5, 0.5], [1.5, 2.5]])
    # a cell size that does not divide the box: the last cell is partial, not dropped
    assert UniformGrid([0.0], [2.5], [1.0]).m == 3


def test_grid_learner_visits_and_codewords():
    cfg = LearnerConfig(dim=2, n_actions=2, scale=(0.5, 0.5), epsilon_start=0.0, epsilon_end=0.0)
    g = GridLearner(cfg, [0.0, 0.0], [1.0, 1.0], [0.5, 0.5])  # 2 x 2 cells of 0.5 (own units)
    np.testing.assert_allclose(g.codewords, [[0.25, 0.25], [0.25, 0.75], [0.75, 0.25],
                                             [0.75, 0.75]])  # fmt: skip
    g.start_trial([0.1, 0.1])
    g.step(0.0, [0.9, 0.1])
    np.testing.assert_array_equal(g.visits, [1, 0, 1, 0])
