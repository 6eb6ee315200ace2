"""Bad input is refused with a clear ValueError and leaves the learner unchanged."""

import hashlib
import json

import numpy as np
import pytest

from tdavq_ros.core import TDAVQ, CheckpointError, GridLearner, LearnerConfig, load, save


def _fingerprint(a):
    return (
        a.q.tobytes(),
        a.eligibility.tobytes(),
        a.codewords.tobytes(),
        a.c_t,
        a.u_t,
        a.acc_reward,
        a.total_steps,
        a.trial,
        json.dumps(a.rng.bit_generator.state),
    )


@pytest.fixture
def agent():
    a = TDAVQ(LearnerConfig(chi=0.3, delta=0.3, epsilon_start=0.5), seed=3)
    rng = np.random.default_rng(0)
    a.start_trial([0.0, 0.0])
    for _ in range(30):
        a.step(float(rng.normal()), rng.uniform(-2, 2, 2))
    return a


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda a: a.step(0.0, [np.nan, 0.0]), "finite"),
        (lambda a: a.step(0.0, [np.inf, 0.0]), "finite"),
        (lambda a: a.step(0.0, [1.0, 2.0, 3.0]), r"shape \(2,\)"),
        (lambda a: a.step(float("nan"), [0.0, 0.0]), "reward must be finite"),
        (lambda a: a.step(float("inf"), [0.0, 0.0]), "reward must be finite"),
        (lambda a: a.set_action(4), "out of range"),
        (lambda a: a.set_action(-1), "out of range"),
        (lambda a: a.set_action(1.5), "integer"),
        (lambda a: a.start_trial([0.0]), "shape"),
    ],
)
def test_bad_input_raises_and_changes_nothing(agent, call, match):
    before = _fingerprint(agent)
    with pytest.raises(ValueError, match=match):
        call(agent)
    assert _fingerprint(agent) == before


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha=0.0), "alpha"),
        (dict(gamma=1.5), "gamma"),
        (dict(delta=-1.0), "delta"),
        (dict(chi=float("nan")), "chi"),
        (dict(bump_rule="bounce"), "bump_rule"),
        (dict(scale=(1.0,)), "scale"),
        (dict(dim=0), "dim"),
        (dict(epsilon_start=2.0), "epsilon_start"),
    ],
)
def test_bad_config_names_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LearnerConfig(**kwargs)


def test_unknown_config_key_named():
    with pytest.raises(ValueError, match="chii"):
        LearnerConfig.from_dict({"chii": 1.0})


def test_step_outside_trial_is_an_error():
    a = TDAVQ(LearnerConfig(), seed=0)
    with pytest.raises(RuntimeError, match="start_trial"):
        a.step(0.0, [0.0, 0.0])


def test_merge_inside_trial_is_an_error(agent):
    with pytest.raises(RuntimeError, match="between trials"):
        agent.merge()


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_corrupt_truncated_wrong_version_wrong_dim(tmp_path, agent):
    path = save(agent, tmp_path / "a.npz")
    good = path.read_bytes()

    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good[: len(good) // 2])
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a checkpoint" * 10)
    for bad in (trunc, junk):
        digest = _sha(bad)
        with pytest.raises(CheckpointError, match=bad.name):
            load(bad)
        assert _sha(bad) == digest  # never damaged

    arrays = dict(np.load(path, allow_pickle=False))
    arrays["format_version"] = np.array(99)
    wrong = tmp_path / "v99.npz"
    np.savez(wrong, **arrays)
    with pytest.raises(CheckpointError, match="format version 99"):
        load(wrong)

    with pytest.raises(CheckpointError, match="dim is 2 but 5 is expected"):
        load(path, expect=LearnerConfig(dim=5))
    with pytest.raises(CheckpointError, match="no such file"):
        load(tmp_path / "missing.npz")
    assert path.read_bytes() == good


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path, agent):
    path = save(agent, tmp_path / "a")
    assert path.name == "a.npz"
    save(agent, path)  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]


def test_grid_checkpoint_roundtrip(tmp_path):
    g = GridLearner(LearnerConfig(), low=[0, 0], high=[3, 3], cell=[1, 1], seed=1)
    g.start_trial([0.5, 0.5])
    g.step(-1.0, [1.5, 0.5])
    g.end_trial()
    h = load(save(g, tmp_path / "g.npz"))
    assert isinstance(h, GridLearner) and h.n_cells == 9
    np.testing.assert_array_equal(g.q, h.q)
