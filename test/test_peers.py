"""The peers comparison end to end (quick mode), and DQN when the baselines extra is there."""

import pytest

from tdavq_ros.peers import dqn_available, peers_for, run_peer, run_peers


def test_peers_quick_writes_table_and_figure(tmp_path):
    rep = run_peers(1, tmp_path, tasks=["critical_maze"], jobs=2, quick=True)
    text = rep.read_text()
    for name in ("TD-AVQ", "uniform grid", "grid, optimistic", "tiles 2x", "tiles 5x", "DQN"):
        assert f"| {name} |" in text, name
    assert (tmp_path / "peers_critical_maze.png").stat().st_size > 1000
    assert "cells" in text and "weights touched" in text


def test_every_peer_reports_costs_and_memory(tmp_path):
    names = [p.name for p in peers_for("peg")]
    r = run_peer("peg", names.index("tiles 5x"), 0, str(tmp_path), True)
    assert r["learn_us"] > 0 and r["decide_us"] > 0 and r["memory"] > 0
    assert r["memory_kind"] == "weights touched" and r["trials"] == 60


@pytest.mark.skipif(dqn_available() is not None, reason=str(dqn_available()))
def test_dqn_runs_through_the_same_task_wrapper(tmp_path):
    names = [p.name for p in peers_for("critical_maze")]
    r = run_peer("critical_maze", names.index("DQN"), 0, str(tmp_path), True)
    assert r["memory_kind"] == "parameters" and r["memory"] > 1000 and r["trials"] >= 1
