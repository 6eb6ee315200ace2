"""Headless training (the runner), tasks and task files."""

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tdavq_ros.core import TDAVQ, load
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import greedy_rollout, learner_rollout, train
from tdavq_ros.training.tasks import Task, TaskParams

BIN = Path(sys.executable).parent


def test_seeded_short_open_maze_run_reaches_the_goal(tmp_path):
    cfg = run_config.load("open_maze").with_learner(epsilon_decay_trials=150)
    agent, res = train(cfg, seed=3, trials=200, out=tmp_path)
    assert np.mean([r.success for r in res[-50:]]) >= 0.9
    assert 5 <= agent.n_cells <= 80  # a few tens of cells, not a full grid (108)
    world = cfg.make_world()
    try:
        reached = [
            greedy_rollout(world, cfg.make_task(), agent, 200, options={"start": s})[0]
            for s in world.starts
        ]
    finally:
        world.close()
    assert np.mean(reached) >= 0.8  # the greedy policy reaches the goal from most starts
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert len(rows) == 200 and set(rows[0]) >= {"trial", "steps", "return", "success", "cells"}
    assert load(tmp_path / "checkpoint.npz").trial == 200


def test_learner_rollout_uses_the_bump_rule_and_leaves_the_agent_alone():
    # One cell at the start (10.5, 0.5) below the goal column; Q(N, E, S, W) = (.5, 0, .9, 0):
    # the greedy action S runs into the outer wall. Frozen greedy bumps until the step limit;
    # the learner's self_td rule lowers Q(S) on every bump (tau = -0.5 + (0.95 - 1) Q(S)),
    # so N wins after a few bumps, and N leads straight up into the goal (y 8-10).
    cfg = run_config.load("open_maze")
    unit = cfg.task.unit
    q = np.array([[0.5, 0.0, 0.9, 0.0]])
    agent = TDAVQ.from_arrays(cfg.learner, np.array([[10.5 * unit, 0.5 * unit]]), q, seed=0)
    world, task = cfg.make_world(), cfg.make_task()
    try:
        frozen = greedy_rollout(world, task, agent, 60, options={"start": (10.5, 0.5)})
        acting = learner_rollout(world, task, agent, 60, options={"start": (10.5, 0.5)})
    finally:
        world.close()
    assert frozen[:2] == (False, 60)
    path = np.array(frozen[2]) / unit
    assert np.allclose(path, [10.5, 0.5])  # never moved
    reached, steps, path = acting
    # each bump first redraws (greedy on the Q before the update), then Q(S) += 0.2 tau zeta
    # with tau = -0.5 - 0.05 Q(S) and the accumulating trace zeta = 1, 1.76, 2.3376 (x 0.76):
    # 0.9 -> 0.7910 -> 0.6011 -> 0.3533, so the 4th bump redraws N; 8 steps N reach y = 8.5
    assert reached and steps == 4 + 8
    assert np.allclose(np.array(path[-1]) / unit, [10.5, 8.5])
    np.testing.assert_array_equal(agent.q, q)  # evaluated on a copy
    assert agent.trial == 0 and agent.total_steps == 0


def test_train_resumes_from_checkpoint(tmp_path):
    cfg = run_config.load("open_maze")
    a, _ = train(cfg, seed=0, trials=30, out=tmp_path)
    b = load(tmp_path / "checkpoint.npz")
    b, res = train(cfg, seed=0, trials=20, out=tmp_path, agent=b)
    assert b.trial == 50 and res[0].trial == 31
    assert len(list(csv.DictReader(open(tmp_path / "metrics.csv")))) == 50


def test_task_rules_from_observations_only():
    t = Task(TaskParams(kind="maze", unit=0.5, goal=(10, 8, 12, 10), bump_penalty=-0.5))
    t.reset({"pose": np.array([1.0, 1.0])})
    x, g, done, bumped = t.step({"pose": np.array([1.0, 1.0])})  # did not move: a bump
    assert bumped and g == -0.5 and not done and x.tolist() == [1.0, 1.0]
    x, g, done, bumped = t.step({"pose": np.array([1.5, 1.0])})  # moved one unit (0.5 m)
    assert not bumped and g == 0.0
    x, g, done, bumped = t.step({"pose": np.array([5.5, 4.5])})  # (11, 9) units: in the goal
    assert done and g == 1.0
    peg = Task(TaskParams(kind="peg", unit=0.005, insert_depth=4.0))
    obs = {"pose": np.array([0.16, -0.021]), "wrench": np.array([1.0, 2.0, 0.1])}
    peg.reset({"pose": np.array([0.16, -0.015]), "wrench": np.zeros(3)})
    x, g, done, bumped = peg.step(obs)
    assert done and x.tolist() == [0.16, -0.021, 1.0, 2.0, 0.1]
    assert peg.scale == (0.005, 0.005, 5.0, 5.0, 0.1) and peg.n_actions == 8


def _write(tmp_path, text):
    p = tmp_path / "task.yaml"
    p.write_text(text)
    return p


BASE = Path(run_config.config_dir() / "open_maze.yaml").read_text()


@pytest.mark.parametrize(
    "change, match",
    [
        (("chi: 0.4", "chii: 0.4"), "chii"),
        (("alpha: 0.2", "alpha: fast"), "alpha"),
        (("trials: 1000", "trials: -5"), "run.trials"),
        (("bump_penalty: -0.5", "bump_penalty: [1]"), "bump_penalty"),
        (("kind: tdavq", "kind: cnn"), "learner.kind"),
    ],
)
def test_bad_config_names_the_key(tmp_path, change, match):
    p = _write(tmp_path, BASE.replace(*change))
    with pytest.raises(ValueError, match=match):
        run_config.load(p)
    r = subprocess.run(
        [str(BIN / "tdavq"), "train", str(p), "--trials", "1"], capture_output=True, text=True
    )
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr


def test_missing_config_file_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.yaml"):
        run_config.load(tmp_path / "nope.yaml")
    with pytest.raises(FileNotFoundError, match="built-in"):
        run_config.load("no_such_task")


def test_task_and_world_sections_agree():
    """The planner's task copy of the geometry must match the sim's (one truth per file)."""
    import yaml

    for name in ("open_maze", "critical_maze", "peg_in_hole"):
        doc = yaml.safe_load((run_config.config_dir() / f"{name}.yaml").read_text())
        sim = doc["tdavq_sim"]["ros__parameters"]
        task = doc["tdavq_planner"]["ros__parameters"]["task"]
        assert task["unit"] == sim["unit"] and task["step"] == sim["step"], name
        if "goal" in task:
            assert task["goal"] == sim["goal"], name
        if "insert_depth" in task:
            assert task["insert_depth"] == sim["insert_depth"], name


# -- the trial log, row by row (the edges the training mutation run named) --------------------


def test_a_trial_row_is_rounded_integer_and_written_as_text(tmp_path):
    from tdavq_ros.training.trial_log import TrialLog, TrialResult

    r = TrialResult(3, 7, 0.12345678, True, 5, 0.98765432, 2, "goal")
    row = r.row()
    assert row == {"trial": 3, "steps": 7, "return": 0.123457, "success": 1, "cells": 5,
                   "epsilon": 0.987654, "merged": 2, "end": "goal"}  # fmt: skip
    assert type(row["success"]) is int
    log = TrialLog(tmp_path / "m.csv")
    log.append(r)
    log.close()
    lines = (tmp_path / "m.csv").read_text().splitlines()
    assert lines == ["trial,steps,return,success,cells,epsilon,merged,end",
                     "3,7,0.123457,1,5,0.987654,2,goal"]  # fmt: skip


def test_a_failing_disk_is_counted_and_named_never_raised(tmp_path, monkeypatch):
    from tdavq_ros.training.trial_log import TrialLog, TrialResult

    log = TrialLog(tmp_path / "m.csv")
    assert (log.failures, log.last_error, log.rows) == (0, "", 0)

    def full(row):
        raise OSError(28, "No space left on device")

    good = log._w.writerow
    log._w.writerow = full
    log.append(TrialResult(1, 2, 0.0, False, 1, 0.5))
    log.append(TrialResult(2, 2, 0.0, False, 1, 0.5))
    assert (log.failures, log.rows) == (2, 0)
    assert log.last_error == "OSError: [Errno 28] No space left on device"
    log._w.writerow = good
    log.append(TrialResult(3, 2, 0.0, False, 1, 0.5))
    assert (log.failures, log.rows, log.last_error) == (2, 1, "")  # the error is cleared

    def eio(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr("tdavq_ros.training.trial_log.os.fsync", eio)
    log.sync()
    assert log.failures == 3 and log.last_error == "OSError: [Errno 5] Input/output error"
    log.close()
    log.sync()  # closed: nothing to push, nothing raised, nothing counted
    log.close()
    assert log.failures == 3


def test_a_resumed_log_keeps_its_numbered_rows_and_reads_blanks_as_zero(tmp_path):
    from tdavq_ros.training.trial_log import TrialLog, read_metrics

    f = tmp_path / "m.csv"
    f.write_text("trial,steps,return,success,cells,epsilon,merged,end\n"
                 "1,5,0.5,1,2,0.9,,goal\n"
                 "junk,5,0.5,1,2,0.9,0,\n"
                 "2,6,0.0,0,2,0.8,1,\n"
                 "3,6,0.0,0,2,0.8,1,limit\n")  # fmt: skip
    log = TrialLog(f, keep=2)  # trials 1 and 2; a row whose trial is no number is dropped
    log.close()
    m = read_metrics(f)
    assert m["trial"].tolist() == [1.0, 2.0] and log.rows == 2
    assert m["merged"].tolist() == [0.0, 1.0]  # a blank number reads as 0
    assert m["end"].tolist() == ["goal", ""]  # a blank end stays blank


def test_a_new_log_starts_empty_over_an_old_one_and_makes_its_folders(tmp_path):
    from tdavq_ros.training.trial_log import TrialLog, read_metrics

    f = tmp_path / "a" / "b" / "m.csv"
    log = TrialLog(f)  # folders made
    log.close()
    f.write_text("trial,steps,return,success,cells,epsilon,merged,end\n1,5,0.5,1,2,0.9,0,goal\n")
    log = TrialLog(f)  # keep 0 (the default): a new log, the old rows gone
    log.close()
    assert read_metrics(f)["trial"].tolist() == [] and log.rows == 0
    assert f.read_bytes() == b"trial,steps,return,success,cells,epsilon,merged,end\r\n"


def test_a_resumed_log_from_a_version_with_another_column_keeps_its_rows(tmp_path):
    from tdavq_ros.training.trial_log import TrialLog

    f = tmp_path / "m.csv"
    f.write_text("trial,steps,return,success,cells,epsilon,merged,end,note\n"
                 "1,5,0.5,1,2,0.9,0,goal,first\n")  # fmt: skip
    log = TrialLog(f, keep=1)
    log.close()
    assert f.read_text().splitlines() == [
        "trial,steps,return,success,cells,epsilon,merged,end", "1,5,0.5,1,2,0.9,0,goal"
    ]  # fmt: skip


def test_the_autosaver_counts_names_and_times_its_writes(tmp_path, monkeypatch):
    from tdavq_ros.core import TDAVQ, LearnerConfig
    from tdavq_ros.training import autosave
    from tdavq_ros.training.autosave import Autosaver

    errors = []
    s = Autosaver(tmp_path / "ck.npz", background=False, on_error=errors.append)
    assert (s.failures, s.last_error, s.last_write_s, s.written) == (0, "", 0.0, 0)
    agent = TDAVQ(LearnerConfig(dim=2, n_actions=4), seed=0)
    s.save(agent)
    assert 0.0 < s.last_write_s < 5.0 and s.last_error == ""

    def full(arrays, path):
        raise OSError("disk full")

    monkeypatch.setattr(autosave, "write", full)
    s.save(agent)
    s.save(agent)
    assert s.failures == 2 and s.last_error == "OSError: disk full"
    assert errors == [f"checkpoint {tmp_path / 'ck.npz'} not written (trial 0): disk full"] * 2


def test_the_config_folder_is_the_ament_share_first_then_the_source_tree(tmp_path, monkeypatch):
    """With tdavq_ros in an ament index (a colcon install), its share/config wins; without
    one, a source checkout's own config/ (so edits there count without a reinstall)."""
    repo = Path(__file__).resolve().parents[1]
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert run_config.config_dir() == repo / "config"
    prefix = tmp_path / "install"
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / "tdavq_ros").touch()
    share = prefix / "share" / "tdavq_ros" / "config"
    share.mkdir(parents=True)
    (share / "open_maze.yaml").write_text((repo / "config" / "open_maze.yaml").read_text())
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert run_config.config_dir() == share


def test_world_factories_are_named_module_colon_attribute_and_get_the_runs_settings(
    tmp_path, monkeypatch
):
    with pytest.raises(ValueError) as e:
        run_config.load_entry_point("sim_bridge.worlds")
    assert str(e.value) == "entry point must look like 'module:attribute', got 'sim_bridge.worlds'"
    for bad in (":from_param_file", "sim_bridge.worlds:"):
        with pytest.raises(ValueError, match="must look like 'module:attribute'"):
            run_config.load_entry_point(bad)
    with pytest.raises(ValueError) as e:
        run_config.load_entry_point("sim_bridge.worlds:nope:x")
    assert str(e.value) == (
        "cannot load world factory 'sim_bridge.worlds:nope:x': module "
        "'sim_bridge.worlds' has no attribute 'nope:x'"
    )  # the first colon
    assert run_config.load_entry_point("os.path:join") is __import__("os").path.join
    cfg = run_config.load("open_maze")
    got = {}

    def factory(spec):
        return lambda path, **kw: got.update(spec=spec, path=path, **kw)

    monkeypatch.setattr(run_config, "load_entry_point", factory)
    cfg.replace(max_steps=77, world_overrides={"seed_walls": 3}).make_world("pkg.mod:make")
    assert got == {"spec": "pkg.mod:make", "path": cfg.path, "max_steps": 77, "seed_walls": 3}
    with pytest.raises(ValueError) as e:
        cfg.replace(path=None).make_world()
    assert str(e.value) == "this configuration has no task file to build a world from"


def test_each_learner_kind_is_built_from_the_task_files_grid_and_tiles():
    """``make_agent``: the grid control on grid.low/high/cell, the tile coder on the same box
    with tiles.tile (grid.cell when empty), n_tilings and traces, each with the run's config
    and seed (its first draw is numpy's for that seed)."""
    from tdavq_ros.core import GridLearner
    from tdavq_ros.core.tiles import TileSarsa

    cfg = run_config.load("open_maze")
    low, high, cell = (0.0, 0.0), (6.0, 5.0), (0.5, 0.5)
    assert (cfg.grid["low"], cfg.grid["high"], cfg.grid["cell"]) == (low, high, cell)
    inv = 1.0 / np.asarray(cfg.learner.scale)
    first = np.random.default_rng(11).random()

    g = cfg.replace(learner_kind="grid").make_agent(11)
    assert type(g) is GridLearner and g.config == cfg.learner
    assert [v.tolist() for v in g.grid_spec] == [list(low), list(high), list(cell)]
    assert g.rng.random() == first

    t = cfg.replace(learner_kind="tiles", tiles={"n_tilings": 4, "traces": "accumulating"})
    t = t.make_agent(11)
    assert type(t) is TileSarsa and t.config == cfg.learner
    assert t.coder.low.tolist() == (np.asarray(low) * inv).tolist()
    assert t.coder.high.tolist() == (np.asarray(high) * inv).tolist()
    assert t.coder.tile.tolist() == (np.asarray(cell) * inv).tolist()  # tiles.tile empty: cell
    assert (t.coder.n_tilings, t.traces) == (4, "accumulating")
    assert t.rng.random() == first
    t = cfg.replace(learner_kind="tiles", tiles={"tile": (1.0, 0.25)}).make_agent(None)
    assert t.coder.tile.tolist() == (np.array([1.0, 0.25]) * inv).tolist()
    assert (t.coder.n_tilings, t.traces) == (8, "replacing")  # TileParams' defaults

    d = cfg.make_agent(11)
    assert type(d) is TDAVQ and d.config == cfg.learner and d.rng.random() == first


def test_a_tasks_actions_inputs_goal_edges_and_bump_rule():
    maze = Task(TaskParams(kind="maze", unit=0.5, step=1.0, goal=(10.0, 8.0, 12.0, 10.0)))
    assert maze.needs == ("pose",) and maze.directions == ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0),
                                                           (-1.0, 0.0))  # fmt: skip
    peg = Task(TaskParams(kind="peg", unit=0.005, insert_depth=4.0))
    assert peg.directions == tuple((math.cos(k * math.pi / 4), math.sin(k * math.pi / 4))
                                   for k in range(8))  # fmt: skip
    assert peg.needs == ("pose", "wrench")
    g = {"pose": None}
    for x, y, inside in [
        (5.0, 4.0, True),
        (6.0, 5.0, True),
        (5.0, 5.0, True),
        (6.0, 4.0, True),  # corners, m
        (4.5, 4.5, False),  # x = 9 units: between goal[1] = 8 and goal[0] = 10, outside
        (5.0 - 1e-9, 4.5, False),
        (6.0 + 1e-9, 4.5, False),
        (5.5, 4.0 - 1e-9, False),
        (5.5, 5.0 + 1e-9, False),
    ]:
        g["pose"] = np.array([x, y])
        assert maze.goal_reached(g) == inside, (x, y)
    at = {"pose": np.array([0.16, -0.02]), "wrench": np.zeros(3)}  # 4 units of 5 mm down
    assert peg.goal_reached(at)
    at["pose"] = np.array([0.16, -0.02 + 1e-9])
    assert not peg.goal_reached(at)
    # headless bump rule: moved less than half a step (0.25 m here); exactly half is a move
    for moved, bumped in ((0.25, False), (0.25 - 1e-9, True)):
        maze.reset({"pose": np.array([1.0, 1.0])})
        assert maze.step({"pose": np.array([1.0 + moved, 1.0])})[3] == bumped, moved
    two = Task(TaskParams(kind="maze", unit=0.5, step=2.0, goal=(10.0, 8.0, 12.0, 10.0)))
    two.reset({"pose": np.array([1.0, 1.0])})  # half a step of 2 units: 0.5 m
    assert (
        two.step({"pose": np.array([1.49, 1.0])})[3]
        and not two.step({"pose": np.array([1.99, 1.0])})[3]
    )


NO_SECTION = "{p}: no section 'tdavq_planner:' (expected 'tdavq_planner: ros__parameters: ...')"


@pytest.mark.parametrize(
    "text, message",
    [
        (None, "parameter file not found: {p}"),
        ("a: [1, 2\n", "{p}: not valid YAML: "),
        ("- 1\n- 2\n", NO_SECTION),
        ("tdavq_sim: {}\n", NO_SECTION),
        ("tdavq_planner: 3\n", "{p}: section 'tdavq_planner' has no 'ros__parameters'"),
        ("tdavq_planner: {x: 1}\n", "{p}: section 'tdavq_planner' has no 'ros__parameters'"),
    ],
)  # fmt: skip
def test_a_parameter_file_that_is_missing_or_malformed_is_named_with_what_is_wrong(
    tmp_path, text, message
):
    p = tmp_path / "t.yaml"
    if text is not None:
        p.write_text(text)
    with pytest.raises((ValueError, FileNotFoundError)) as e:
        run_config.read_params(p, "tdavq_planner")
    assert str(e.value).startswith(message.format(p=p)), str(e.value)


def test_a_task_file_key_outside_the_groups_is_named_and_the_nodes_own_keys_pass(tmp_path):
    """Flat keys: ``<group>.<name>`` for the task-file groups; the planner's own settings,
    use_sim_time and ros.* are skipped; anything else is refused, naming the file and key."""
    base = run_config.read_params(run_config.resolve("open_maze"), "tdavq_planner")
    ok = {**base, "save_every": 3, "use_sim_time": True, "ros.qos": 1}
    assert run_config.RunConfig.from_params(ok).trials == run_config.load("open_maze").trials
    for bad in ("save_everyy", "task", "wrong.alpha"):
        with pytest.raises(ValueError) as e:
            run_config.RunConfig.from_params({**base, bad: 1}, Path("f.yaml"))
        assert str(e.value).startswith(f"f.yaml: unknown parameter {bad!r} (groups: task., "), bad
    with pytest.raises(ValueError) as e:  # the group is the part before the first dot
        run_config.RunConfig.from_params({**base, "grid.cell.x": 1}, Path("f.yaml"))
    assert str(e.value) == "f.yaml: unknown parameter(s): grid.cell.x"
    with pytest.raises(ValueError) as e:
        run_config.RunConfig.from_params({**base, "nope": 1})
    assert str(e.value).startswith("unknown parameter 'nope'")  # no file: no prefix
    with pytest.raises(ValueError) as e:
        run_config.RunConfig.from_params({**base, "grid.cell": [-1.0, 0.5]})
    assert "grid.cell" in str(e.value)


def test_without_a_source_tree_or_ament_the_config_folder_is_the_pip_share(tmp_path, monkeypatch):
    """A pip install: ``<sys.prefix>/share/tdavq_ros/config``; none anywhere: an error that
    lists where it looked."""
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setattr(run_config, "__file__", str(tmp_path / "a" / "b" / "c" / "run_config.py"))
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    share = tmp_path / "venv" / "share" / "tdavq_ros" / "config"
    with pytest.raises(FileNotFoundError) as e:
        run_config.config_dir()
    assert str(e.value) == (f"no tdavq_ros config folder found (looked in "
                            f"{[tmp_path / 'a' / 'config', share]})")  # fmt: skip
    share.mkdir(parents=True)
    (share / "open_maze.yaml").write_text("x: 1\n")
    assert run_config.config_dir() == share


def test_a_log_line_torn_after_a_comma_is_dropped_on_resume(tmp_path):
    from tdavq_ros.training.trial_log import TrialLog, read_metrics

    f = tmp_path / "m.csv"
    f.write_text("trial,steps,return,success,cells,epsilon,merged,end\n"
                 "1,5,0.5,1,2,0.9,0,goal\n"
                 "2,6,0.0,0,2,")  # killed while writing trial 2: its epsilon is blank  # fmt: skip
    TrialLog(f, keep=5).close()
    assert read_metrics(f)["trial"].tolist() == [1.0]


def test_task_file_values_the_learner_or_grid_cannot_take_are_refused_with_the_reason():
    base = run_config.read_params(run_config.resolve("open_maze"), "tdavq_planner")
    path = run_config.resolve("open_maze")
    first = {"save_every": 3, "use_sim_time": True, **base}  # the node's keys first
    assert run_config.RunConfig.from_params(first, path) == run_config.load("open_maze")
    no_grid = {k: v for k, v in base.items() if not k.startswith("grid.")}
    cases = [
        ({"learner.dim": 3}, "learner.dim comes from the task; remove it"),
        ({"learner.n_actions": 8}, "learner.n_actions comes from the task; remove it"),
        ({"learner.scale": [1.0, 1.0]}, "learner.scale comes from the task; remove it"),
        ({"run.trialz": 1}, "unknown parameter(s): run.trialz"),
        ({"grid.celll": 1}, "unknown parameter(s): grid.celll"),
        ({"grid.low": [0.0, 0.0, 0.0]}, "grid.low must be a list of 2 numbers, got [0.0, 0.0, 0.0]"),  # noqa: E501
    ]  # fmt: skip
    for change, message in cases:
        with pytest.raises(ValueError) as e:
            run_config.RunConfig.from_params({**base, **change}, Path("f.yaml"))
        assert str(e.value) == f"f.yaml: {message}", change
    for kind in ("grid", "tiles"):
        with pytest.raises(ValueError) as e:
            run_config.RunConfig.from_params({**no_grid, "learner.kind": kind})
        assert str(e.value) == f"learner.kind {kind} needs grid.low, grid.high and grid.cell"
        part = {**no_grid, "learner.kind": kind, "grid.low": [0.0, 0.0], "grid.high": [6.0, 5.0]}
        with pytest.raises(ValueError, match=r"needs grid\.low, grid\.high and grid\.cell"):
            run_config.RunConfig.from_params(part)
    assert run_config.RunConfig.from_params({**base, "learner.kind": "grid"}).learner_kind == "grid"


WS = "task.workspace must be [x0, y0, x1, y1] with x1 > x0, y1 > y0, or empty: "
GOAL = "task.goal must be [x0, y0, x1, y1] with x1 > x0, y1 > y0: "


@pytest.mark.parametrize(
    "values, message",
    [
        ({"workspace": (0.0, 0.0, 5.0)}, WS + "[0.0, 0.0, 5.0]"),
        ({"workspace": (0.0, 0.0, 0.0, 5.0)}, WS + "[0.0, 0.0, 0.0, 5.0]"),
        ({"workspace": (0.0, 5.0, 5.0, 5.0)}, WS + "[0.0, 5.0, 5.0, 5.0]"),
        ({"workspace": (0.0, 2.0, 1.0, 3.0)}, None),  # x1 (1) > x0 (0) though x1 < y0
        ({"goal": (1.0, 1.0, 2.0)}, GOAL + "[1.0, 1.0, 2.0]"),
        ({"goal": (1.0, 1.0, 1.0, 2.0)}, GOAL + "[1.0, 1.0, 1.0, 2.0]"),
        ({"goal": (1.0, 2.0, 3.0, 2.0)}, GOAL + "[1.0, 2.0, 3.0, 2.0]"),
        ({"goal": (0.0, 2.0, 1.0, 3.0)}, None),
        ({"kind": "peg", "goal": (1.0,)}, None),  # the peg has no goal region
        ({"unit": 0.0}, "task.unit"),
        ({"unti": 0.5}, "unknown task parameter(s): unti"),
    ],
)  # fmt: skip
def test_task_parameters_are_checked_with_messages_that_name_them(values, message):
    if message is None:
        TaskParams.from_dict(values)
        return
    with pytest.raises(ValueError) as e:
        TaskParams.from_dict(values)
    assert str(e.value).startswith(message), str(e.value)


def test_a_task_file_is_found_by_path_or_built_in_name_and_a_missing_one_is_named(tmp_path):
    cfg = run_config.config_dir()
    assert run_config.resolve("peg_in_hole") == cfg / "peg_in_hole.yaml"
    for suffix in (".yaml", ".yml"):
        with pytest.raises(FileNotFoundError) as e:
            run_config.resolve(tmp_path / f"gone{suffix}")
        assert str(e.value) == f"task file not found: {tmp_path / f'gone{suffix}'}"
    other = tmp_path / "task.txt"  # an existing file by any name is a path
    other.write_text("x: 1\n")
    assert run_config.resolve(other) == other
    with pytest.raises(FileNotFoundError) as e:
        run_config.resolve("no_such_task")
    assert str(e.value) == ("no task file or built-in task 'no_such_task' (built-in: "
                            "critical_maze, office, open_maze, peg_in_hole)")  # fmt: skip


def test_the_tile_coders_settings_come_from_the_files_tiles_group():
    base = run_config.read_params(run_config.resolve("open_maze"), "tdavq_planner")
    cfg = run_config.RunConfig.from_params({**base, "tiles.n_tilings": 4, "tiles.tile": [],
                                            "run.merge_every": 7, "run.trials": 77,
                                            "run.max_steps": 55})  # fmt: skip
    assert cfg.tiles == {"n_tilings": 4}  # an empty tile: not given
    assert (cfg.merge_every, cfg.trials, cfg.max_steps) == (7, 77, 55)
    cfg = run_config.RunConfig.from_params({**base, "tiles.tile": [1.0, 0.5]})
    assert cfg.tiles == {"tile": (1.0, 0.5)}
    for change, message in (
        ({"tiles.tile": [1.0]}, "f.yaml: tiles.tile must be a list of 2 numbers"),
        ({"tiles.tilez": 1}, "f.yaml: unknown parameter(s): tiles.tilez"),
    ):
        with pytest.raises(ValueError) as e:
            run_config.RunConfig.from_params({**base, **change}, Path("f.yaml"))
        assert str(e.value) == message
