"""The peers comparison end to end (quick mode), and DQN when the baselines extra is there."""

import json

import numpy as np
import pytest

from tdavq_ros.experiments.peers import (
    DQN_SHARE,
    dqn_available,
    lineup_for,
    parse_overrides,
    parse_trials,
    peer_dir,
    peers_for,
    run_peer,
    run_peers,
    select_runs,
    task_config,
    verdict,
)
from tdavq_ros.experiments.runs import SOLVED


def test_peers_quick_writes_table_and_figure(tmp_path):
    rep = run_peers(1, tmp_path, tasks=["critical_maze"], jobs=2, quick=True)
    text = rep.read_text()
    for name in ("TD-AVQ", "uniform grid", "grid, optimistic", "tiles 2x", "tiles 5x", "DQN"):
        assert f"| {name} |" in text, name
    assert (tmp_path / "peers_critical_maze.png").stat().st_size > 1000
    assert (tmp_path / "peers_critical_maze_costs.png").stat().st_size > 1000
    # the verdict's first sentence, from the runs' own per-trial successes
    runs = {
        peer.name: peer_dir(tmp_path, "critical_maze", peer) / "seed0" / "success.npy"
        for peer in lineup_for("peers", "critical_maze", DQN_SHARE)
    }
    solved = {n: float(np.mean(np.load(f)[-100:])) >= SOLVED for n, f in runs.items() if f.exists()}
    assert len(solved) >= 5  # every learner but DQN (skipped without the baselines extra)
    if any(solved.values()):
        best = ", ".join(n for n, ok in solved.items() if ok)
        assert f"Most seeds solved: {best} (1/1)." in text
    else:
        assert "No learner solved a seed." in text
    assert "cells" in text and "weights touched" in text


def test_ablation_lineup_runs_its_options_and_counts_lucky_successes(tmp_path):
    rep = run_peers(1, tmp_path, tasks=["critical_maze"], jobs=2, quick=True, lineup="ablation")
    assert rep.name == "ABLATION.md"
    runs = {r["peer"]: r for r in json.loads((tmp_path / "peers.json").read_text())}
    expected = {
        "TD-AVQ": ("epsilon", "cell"),
        "TD-AVQ no persistence": ("epsilon", "none"),
        "TD-AVQ ez mu=2": ("ez", "cell"),
        "uniform grid": ("epsilon", "cell"),
        "grid ez mu=2": ("ez", "cell"),
        "grid ez mu=1.5": ("ez", "cell"),
        "grid ez mu=2 gamma=0.99": ("ez", "cell"),
        "tiles 5x ez mu=2": ("ez", "cell"),
        "tiles 5x ez mu=2 gamma=0.99": ("ez", "cell"),
    }
    assert {n: (r["exploration"], r["persistence"]) for n, r in runs.items()} == expected
    assert runs["grid ez mu=1.5"]["ez_mu"] == 1.5 and runs["grid ez mu=2"]["ez_mu"] == 2.0
    assert runs["grid ez mu=2 gamma=0.99"]["gamma"] == runs["tiles 5x ez mu=2 gamma=0.99"]["gamma"]
    assert runs["grid ez mu=2 gamma=0.99"]["gamma"] == 0.99
    maze_gamma = task_config("critical_maze").learner.gamma
    assert maze_gamma != 0.99 and runs["grid ez mu=2"]["gamma"] == maze_gamma
    text = rep.read_text()
    for name in runs:
        ok = np.load(tmp_path / "critical_maze" / name.replace(" ", "_").replace(",", "")
                     / "seed0" / "success.npy")  # fmt: skip
        row = next(line for line in text.splitlines() if line.startswith(f"| {name} |"))
        assert row.split(" | ")[4] == str(int(ok[:100].sum())), name  # the "lucky" column
    assert (tmp_path / "ablation_critical_maze.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="unknown lineup 'x'"):
        run_peers(1, tmp_path, tasks=["peg"], quick=True, lineup="x")


def test_every_peer_reports_costs_and_memory(tmp_path):
    names = [p.name for p in peers_for("peg")]
    r = run_peer("peg", names.index("tiles 5x"), 0, str(tmp_path), 20)
    assert r["learn_us"] > 0 and r["decide_us"] > 0 and r["memory"] > 0
    assert r["memory_kind"] == "weights touched" and r["trials"] == 20
    # --resume reads a finished run back instead of running it again
    (tmp_path / "peg" / "tiles_5x" / "seed0" / "summary.json").write_text(
        json.dumps({**r, "marker": 1})
    )
    assert run_peer("peg", names.index("tiles 5x"), 0, str(tmp_path), 20, resume=True)["marker"]
    assert "marker" not in run_peer(
        "peg", names.index("tiles 5x"), 0, str(tmp_path), 10, resume=True
    )


def test_trial_budgets_parse_and_name_the_bad_part():
    assert parse_trials("critical_maze=3000, peg=50") == {"critical_maze": 3000, "peg": 50}
    assert parse_trials(None) == {}
    for bad in ("maze=10", "peg=0", "peg", "peg=x"):
        with pytest.raises(ValueError, match=bad.split("=")[0]):
            parse_trials(bad)
    with pytest.raises(ValueError, match="dqn_share"):
        peers_for("peg", dqn_share=0.0)


@pytest.mark.skipif(dqn_available() is not None, reason=str(dqn_available()))
def test_dqn_runs_through_the_same_task_wrapper(tmp_path):
    names = [p.name for p in peers_for("critical_maze")]
    r = run_peer("critical_maze", names.index("DQN"), 0, str(tmp_path), 60, dqn_share=0.1)
    assert r["memory_kind"] == "parameters" and r["memory"] > 1000 and r["trials"] == 6
    assert len(np.load(tmp_path / "critical_maze" / "DQN" / "seed0" / "success.npy")) == 6


def _row(solved, t90=-1, steps=float("nan")):
    return {"solved": solved, "trial_90pct": t90, "final_steps": steps}


def test_verdict_says_where_a_peer_beats_tdavq():
    td = [_row(True, 800, 70), _row(False)]
    text = " ".join(verdict({"TD-AVQ": td, "grid": [_row(False), _row(False)]}))
    assert "Most seeds solved: TD-AVQ (1/2)" in text and "No peer beats" in text
    text = " ".join(verdict({"TD-AVQ": td, "tiles": [_row(True, 300, 60), _row(True, 400, 65)]}))
    assert "tiles solves more seeds (2 vs 1)" in text
    text = " ".join(verdict({"TD-AVQ": td, "tiles": [_row(True, 300, 90), _row(False)]}))
    assert "tiles reaches 90 % sooner (trial 300 vs 800)" in text and "shorter" not in text
    assert (
        verdict({"TD-AVQ": [_row(False)], "grid": [_row(False)]})[0] == "No learner solved a seed."
    )
    text = " ".join(verdict({"TD-AVQ": td, "DQN": [_row(False, 250), _row(False)]}))
    assert "DQN reaches 90 % sooner in 1/2 seeds (trial 250 vs 800) but holds it in fewer" in text


def test_unknown_learner_is_named(tmp_path):
    with pytest.raises(ValueError, match="'SAC'"):
        run_peers(1, tmp_path, tasks=["peg"], quick=True, learners=["SAC"])


def test_learners_are_chosen_per_task():
    # the ablation's tile size differs per task (5 cells on the maze, 2 on the peg) and the
    # horizon row is on the maze only: every task's own rows run, by default and by name
    lineups = {t: lineup_for("ablation", t) for t in ("critical_maze", "peg")}
    names = {t: [p.name for p in ps] for t, ps in lineups.items()}
    assert "tiles 5x ez mu=2" in names["critical_maze"] and "tiles 2x ez mu=2" in names["peg"]
    assert not [n for n in names["peg"] if "gamma" in n]
    every = select_runs(lineups, None, 2)
    assert len(every) == 2 * (len(names["critical_maze"]) + len(names["peg"]))
    assert ("peg", names["peg"].index("tiles 2x ez mu=2"), 1) in every
    picked = select_runs(lineups, ["tiles 5x ez mu=2", "tiles 2x ez mu=2", "TD-AVQ"], 1)
    assert picked == [
        ("critical_maze", 0, 0),
        ("critical_maze", names["critical_maze"].index("tiles 5x ez mu=2"), 0),
        ("peg", 0, 0),
        ("peg", names["peg"].index("tiles 2x ez mu=2"), 0),
    ]
    with pytest.raises(ValueError, match="'tiles 3x ez mu=2'"):
        select_runs(lineups, ["tiles 3x ez mu=2"], 1)


def test_learner_settings_for_every_learner():
    assert parse_overrides(["gamma=0.99", "epsilon_decay_trials=50"]) == {
        "gamma": 0.99,
        "epsilon_decay_trials": 50,
    }
    for bad in ("scale=1", "dim=3", "gamma", "gamma=x"):
        with pytest.raises(ValueError, match=bad.split("=")[0]):
            parse_overrides([bad])


def test_settings_reach_the_run_and_its_summary(tmp_path):
    names = [p.name for p in peers_for("critical_maze")]
    r = run_peer("critical_maze", names.index("uniform grid"), 0, str(tmp_path), 3, overrides={})
    r2 = run_peer(
        "critical_maze",
        names.index("uniform grid"),
        0,
        str(tmp_path),
        3,
        resume=True,
        overrides={"gamma": 0.99},
    )
    assert r["overrides"] == {} and r2["overrides"] == {"gamma": 0.99} and "resumed" not in r2
    assert r["gamma"] == 0.95 and r2["gamma"] == 0.99  # the learner was built with it


def test_a_peer_learns_on_the_compiled_path_and_its_step_is_timed_on_the_reference(
    tmp_path, monkeypatch
):
    """The same peer run with the fast path on and off: the same trials (the kernel's numbers
    are the reference's), each summary saying which path it took, both with a learning-step
    cost (timed on the reference path either way)."""
    pytest.importorskip("numba", reason="the [fast] extra is not installed")
    names = [p.name for p in peers_for("critical_maze")]
    runs = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("TDAVQ_FAST", flag)
        r = run_peer("critical_maze", names.index("tiles 5x"), 0, str(tmp_path / flag), 15)
        d = tmp_path / flag / "critical_maze" / "tiles_5x" / "seed0"
        runs[flag] = r, np.load(d / "steps.npy"), np.load(d / "success.npy")
    assert runs["1"][0]["path"] == "compiled" and runs["0"][0]["path"] == "reference"
    assert np.array_equal(runs["1"][1], runs["0"][1]) and runs["1"][1].sum() > 5000
    assert np.array_equal(runs["1"][2], runs["0"][2])
    assert runs["1"][0]["learn_us"] > 0 and runs["0"][0]["learn_us"] > 0


@pytest.mark.parametrize("kind", ["tdavq", "tiles"])
def test_the_learning_cost_is_timed_on_a_copy_that_leaves_the_learner_as_it_was(kind):
    from tdavq_ros import fast
    from tdavq_ros.experiments.peers import LEARN_TIMED, learning_cost
    from tdavq_ros.training.runner import train

    cfg = task_config("critical_maze").replace(learner_kind=kind)
    world = cfg.make_world()
    try:
        agent, _ = train(cfg, seed=0, trials=3, world=world)
        before = fast.run_state(agent, world)
        ns = learning_cost(cfg, agent, world)
        after = fast.run_state(agent, world)
    finally:
        world.close()
    assert len(ns) >= LEARN_TIMED and min(ns) > 0
    assert before["world_rng"] != after["world_rng"]  # further trials ran in the world ...
    for k in before.keys() - {"world_rng"}:  # ... on a copy of the learner
        a, b = before[k], after[k]
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, k


def test_the_path_column_says_what_ran_every_step():
    from types import SimpleNamespace

    from tdavq_ros.experiments.peers import path_taken
    from tdavq_ros.training.trial_log import TrialResult

    res = [TrialResult(i + 1, 30, 0.0, False, 1, 0.5, 0, "limit") for i in range(4)]
    assert path_taken(SimpleNamespace(steps=120), res) == "compiled"
    assert path_taken(SimpleNamespace(steps=30), res) == "compiled 25%"
    assert path_taken(SimpleNamespace(steps=0), res) == "reference"  # tables turned off
    assert path_taken("no kernel for the learner DQN", res) == "reference"
