"""The report, the sweep table and a run's summary, in-process, from per-seed records built here.

Every expected number is computed in the test (the statistics module, plain loops over the
records), every verdict is checked on both sides of its threshold, and every file the writers
produce is read back as text. No training: these are the layers above the runs.
"""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tdavq_ros.experiments import report, runs, sweep
from tdavq_ros.experiments.backend import Run, execute


def stat(vals, fmt="{:.0f}"):
    """'median (min to max)' over the defined values, written here from the statistics module."""
    v = [x for x in vals if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return "n/a"
    med, lo, hi = fmt.format(statistics.median(v)), min(v), max(v)
    return med if lo == hi else f"{med} ({fmt.format(lo)}–{fmt.format(hi)})"


def table(summaries) -> dict[str, tuple[str, str, str]]:
    return {claim: (paper, ours, verdict) for claim, paper, ours, verdict in report.rows(summaries)}


# -- the report's rows, one experiment at a time ---------------------------------------------


def test_stat_is_the_median_and_range_of_the_defined_values():
    assert report._stat([3, 1, 2]) == "2 (1–3)"
    assert report._stat([1, 2]) == "2 (1–2)"  # numpy's median 1.5, formatted to no decimals
    assert report._stat([5, 5, 5]) == "5"  # all equal: one value
    assert report._stat([None, math.nan, 7]) == "7"  # None and NaN: not measured
    assert report._stat([None, math.nan]) == "n/a"
    assert report._stat([]) == "n/a"
    assert report._stat([1.234, 1.5], "{:.2f}") == "1.37 (1.23–1.50)"


@pytest.mark.parametrize("cells, verdict", [([44, 44, 10], "close"), ([45, 45, 10], "more cells")])
@pytest.mark.parametrize("reach, yes", [([0.8, 0.8, 0.1], "yes"), ([0.79, 0.79, 1.0], "no")])
def test_the_open_maze_rows_judge_the_median_at_each_threshold(cells, verdict, reach, yes):
    f5 = [
        {"variant": "tdavq", "seed": k, "cells_before_extension": c, "greedy_reach": g,
         "lattice_states": 100 + k, "trials": 50}
        for k, (c, g) in enumerate(zip(cells, reach))
    ]  # fmt: skip
    f5.append(
        {
            "variant": "early",
            "seed": 0,
            "cells_before_extension": 999,
            "greedy_reach": 0.0,
            "lattice_states": 1,
            "trials": 10,
        }
    )  # fmt: skip  (another variant: not counted)
    got = table({"fig5": {"runs": f5}})
    assert got["Open maze: cells after the first trials (Fig. 5a)"] == ("22", stat(cells), verdict)
    assert got["Open maze: greedy policy reaches the goal from the starts"] == (
        "almost everywhere",
        stat([100 * g for g in reach], "{:.0f} %"),
        yes,
    )
    assert got["Open maze: states of a full-resolution grid"] == ("> 100", "101 (100–102)", "same")


@pytest.mark.parametrize(
    "variant, cells, verdict",
    [
        ("no-merge", [255, 255], "close"),  # |255 - 204| = 51 = 0.25 x 204
        ("no-merge", [256, 256], "fewer cells"),
        ("no-merge", [153, 153], "close"),
        ("no-merge", [152, 152], "fewer cells"),
        ("faithful", [1, 1], ""),  # no paper number: no verdict
    ],
)
def test_the_critical_maze_rows_of_the_other_variants(variant, cells, verdict):
    rs = [
        {"variant": variant, "seed": k, "cells": c, "solved": k == 0, "greedy_stretch": 1.25,
         "cells_on_path": 9, "max_cells": 9}
        for k, c in enumerate(cells)
    ]  # fmt: skip
    label = {"no-merge": "without merging", "faithful": "paper-faithful reading"}[variant]
    got = table({"fig6": {"runs": rs}})
    paper = {"no-merge": "204", "faithful": "–"}[variant]
    assert got[f"Critical maze {label}: cells after 5000 trials (Figs. 6, 7)"] == (
        paper, stat(cells), verdict)  # fmt: skip
    solved = "solved" if variant != "faithful" else "–"
    assert got[f"Critical maze {label}: seeds solved (≥ 90 % over last 100)"] == (
        solved,
        "1/2",
        "no",
    )  # fmt: skip  1 of 2 < 0.8 x 2
    assert got[f"Critical maze {label}: greedy path / shortest path"] == (
        "≤ 1.25 (target)", "1.25", "yes")  # fmt: skip
    # the merge-only rows are not written for the other variants
    assert "Critical maze: cells visited on the greedy path" not in got
    assert not any("merging never leaves" in c for c in got)


def test_a_variant_with_no_greedy_path_says_so():
    rs = [{"variant": "merge", "seed": 0, "cells": 90, "solved": True,
           "greedy_stretch": math.nan, "cells_on_path": math.nan, "max_cells": 150}]  # fmt: skip
    got = table({"fig6": {"runs": rs}})
    assert got["Critical maze with merging: greedy path / shortest path"][1:] == ("n/a", "no")
    assert got["Critical maze: cells visited on the greedy path"][1:] == ("n/a", "–")
    assert got["Critical maze: peak cells before merging brings them down (Fig. 7)"][1:] == (
        "150", "close")  # fmt: skip


@pytest.mark.parametrize(
    "merge, no_merge, never_more, same",
    [
        # (cells, success) per seed
        ([(90, 0.90), (100, 0.95)], [(90, 0.95), (120, 0.90)], "yes", "yes"),  # equal counts
        ([(91, 0.90), (100, 0.80)], [(90, 0.95), (120, 0.94)], "no", "no"),  # 0.85 vs 0.945
        ([(50, 0.90), (60, 0.90)], [(80, 0.851), (90, 0.851)], "yes", "yes"),  # 0.049 apart
        ([(50, 0.90), (60, 0.90)], [(80, 0.849), (90, 0.849)], "yes", "no"),  # 0.051 apart
    ],
)
def test_merging_against_no_merging_is_judged_seed_by_seed(merge, no_merge, never_more, same):
    def rec(variant, k, c, s):
        return {"variant": variant, "seed": k, "cells": c, "success_last100": s, "solved": True,
                "greedy_stretch": 1.0, "cells_on_path": 10, "max_cells": 100}  # fmt: skip

    m = [rec("merge", k, c, s) for k, (c, s) in enumerate(merge)]
    n = [rec("no-merge", k, c, s) for k, (c, s) in enumerate(no_merge)]
    n.append(rec("no-merge", 7, 1, 0.0))  # a seed the merge runs lack: not paired
    got = table({"fig6": {"runs": m + n}})
    pairs = [(a[0], b[0]) for a, b in zip(merge, no_merge)]
    assert got["Critical maze: merging never leaves more cells than no merging"] == (
        "yes", f"{sum(a <= b for a, b in pairs)}/{len(pairs)} seeds", never_more)  # fmt: skip
    sm = statistics.median(s for _, s in merge)
    sn = statistics.median([s for _, s in no_merge] + [0.0])
    assert got["Critical maze: merging and no merging learn equally well (Fig. 8)"] == (
        "equally well", f"success over last 100: {sm:.0%} vs {sn:.0%}", same)  # fmt: skip


@pytest.mark.parametrize(
    "cells, successes, same, reached",
    [
        ([1200, 1500], [0, 0], "same", "same"),
        ([1800, 1800], [0, 3], "same", "differs"),
        ([1199, 1199], [0, 0], "differs", "same"),
        ([1801, 1801], [0, 0], "differs", "same"),
    ],
)
def test_the_grid_maze_rows(cells, successes, same, reached):
    g = [
        {"variant": "grid", "seed": k, "cells": c, "successes": s, "solved": False,
         "first_success": 40 if s else -1}
        for k, (c, s) in enumerate(zip(cells, successes))
    ]  # fmt: skip
    got = table({"grid-maze": {"runs": g}})
    med = statistics.median(cells)
    assert got["Uniform grid on the critical maze: states"] == ("about 1500", f"{med:.0f}", same)
    first = stat([40 if s else -1 for s in successes])
    assert got["Uniform grid: reaches the goal in 10,000 trials of ≤ 1000 steps"] == (
        "never",
        f"first success at trial {first}; {stat(successes)} successes; solved 0/2",
        reached,
    )


@pytest.mark.parametrize(
    "success, steps, yes_success, yes_steps",
    [
        ([0.96, 0.96, 0.5], [99, 99, 300], "yes", "yes"),
        ([0.95, 0.95, 1.0], [100, 100, 10], "no", "no"),
        ([1.0, 1.0, 1.0], [math.nan, 50, 98], "yes", "yes"),  # nan: a seed with no success
    ],
)
def test_the_peg_rows(success, steps, yes_success, yes_steps):
    p = [{"variant": "tdavq", "seed": k, "success_last100": s, "final_steps": f,
          "trial_90pct": 1000 * (k + 1), "cells": 30 + k}
         for k, (s, f) in enumerate(zip(success, steps))]  # fmt: skip
    got = table({"peg": {"runs": p}})
    assert got["Peg-in-hole: success over the last 100 trials (Fig. 12)"] == (
        "> 95 %", stat([100 * s for s in success], "{:.0f} %"), yes_success)  # fmt: skip
    assert got["Peg-in-hole: steps to insertion at the end (Fig. 11)"] == (
        "< 100", stat(steps), yes_steps)  # fmt: skip
    assert got["Peg-in-hole: trial at which 100-trial success first reaches 90 %"] == (
        "about 8000", "2000 (1000–3000)", "")  # fmt: skip
    assert got["Peg-in-hole: cells"] == ("–", "31 (30–32)", "")


@pytest.mark.parametrize(
    "cells, successes, same, lucky",
    [
        ([19001, 19001], [0, 0], "same", "same"),
        ([19000, 19000], [0, 2], "differs", "differs: a few lucky, never learnt"),
    ],
)
def test_the_grid_peg_rows(cells, successes, same, lucky):
    gp = [{"variant": "grid", "seed": k, "cells": c, "successes": s, "solved": False}
          for k, (c, s) in enumerate(zip(cells, successes))]  # fmt: skip
    got = table({"grid-peg": {"runs": gp}})
    assert got["Fixed grid on peg-in-hole: states"] == ("> 19,000", f"{cells[0]:,}", same)
    assert got["Fixed grid on peg-in-hole: successful insertions in 10,000 trials"] == (
        "none", f"{stat(successes)} successes, solved 0/2", lucky)  # fmt: skip


def test_no_summaries_no_rows_and_a_missing_summary_is_skipped(tmp_path):
    assert report.rows({}) == []
    (tmp_path / "peg").mkdir()
    (tmp_path / "peg" / "summary.json").write_text(json.dumps({"runs": [], "title": "t"}))
    assert report.load_summaries(tmp_path, ["fig5", "peg"]) == {"peg": {"runs": [], "title": "t"}}


# -- the report's notes and file -------------------------------------------------------------


def _fig6(m_cells, n_cells):
    def rec(v, k, c):
        return {"variant": v, "seed": k, "cells": c, "success_last100": 1.0, "solved": True,
                "greedy_stretch": 1.0, "cells_on_path": 10, "max_cells": 100}  # fmt: skip

    return [rec("merge", k, c) for k, c in enumerate(m_cells)] + [
        rec("no-merge", k, c) for k, c in enumerate(n_cells)
    ]


def test_the_notes_give_the_numbers_of_the_records():
    notes = report.notes({"fig6": {"runs": _fig6([60, 130], [200, 120])}})
    (cells,) = notes
    # medians 95 and 160: 1 - 95/160 = 40.6 % fewer; seed 1 ends with more cells (130 > 120)
    assert "stay near 160 without merging" in cells and "95 with it" in cells
    assert "41 % fewer where" in cells
    assert "; in 1 of 2 seeds it even ends with more cells." in cells
    (cells,) = report.notes({"fig6": {"runs": _fig6([60, 100], [200, 120])}})
    assert "even ends with more" not in cells and "so merging has less to remove. How" in cells

    faithful = [{"variant": "faithful", "seed": 0}]
    assert [
        "never gets beyond one cell" in n for n in report.notes({"fig6": {"runs": faithful}})
    ] == [True]
    grid = [{"variant": "grid", "seed": 0, "successes": 0}]
    assert report.notes({"grid-maze": {"runs": grid}}) == []
    grid[0]["successes"] = 2
    assert ["random-walk" in n for n in report.notes({"grid-maze": {"runs": grid}})] == [True]
    peg = [{"variant": "tdavq", "trial_90pct": t} for t in (3000, 4001, 9000)]
    (n,) = report.notes({"peg": {"runs": peg}})
    assert "(median trial 4001)" in n


def test_core_time_says_what_was_read_back():
    rs = [{"wall_s": 60.0}, {"wall_s": 30.0, "resumed": True}, {"wall_s": 90.0}]
    assert report._core_time(rs) == (
        " for this invocation (3.0 core-min summed over the runs, 1 of 3 read back from an "
        "earlier invocation with --resume)"
    )
    assert report._core_time([{"wall_s": 6.0}, {}]) == " (0.1 core-min summed over the runs)"


def test_the_report_file_has_header_table_figures_merging_and_per_experiment_lines(tmp_path):
    peg = [{"variant": "tdavq", "seed": k, "success_last100": 1.0, "final_steps": 50,
            "trial_90pct": 400, "cells": 20, "wall_s": 120.0} for k in range(2)]  # fmt: skip
    grid = [{"variant": "grid", "seed": 0, "cells": 20000, "successes": 0, "solved": False,
             "wall_s": 60.0}]  # fmt: skip
    summaries = {
        "peg": {"title": "Peg-in-hole", "runs": peg, "wall_s": 150.0, "seeds": 2},
        "grid-peg": {"title": "Grid on the peg", "runs": grid, "wall_s": 66.0, "seeds": 1},
    }
    (tmp_path / "peg").mkdir()
    for name in ("b.png", "a.png", "notes.txt"):
        (tmp_path / "peg" / name).write_text("x")
    (tmp_path / "g.png").write_text("x")  # grid-peg's files are in out itself: dirs "."
    (tmp_path / "merging").mkdir()
    (tmp_path / "merging" / "MERGING.md").write_text("# Merge study\n\n![f](frontier.png)\nplain\n")
    path = report.write(tmp_path, summaries, 600.0, 2, True, dirs={"grid-peg": "."})
    assert path == tmp_path / "REPORT.md"
    lines = path.read_text().splitlines()
    assert lines[0] == "# TD-AVQ reproduction report"
    assert lines[2] == (
        "Seeds: 2 per experiment (grid-peg: 1) (quick mode: fewer trials, numbers not "
        "comparable). Wall time: 10.0 min (5.0 core-min summed over the runs). "
        "Ours: median (min–max) over seeds."
    )
    rows = [ln for ln in lines if ln.startswith("| ") and not ln.startswith("| claim")]
    assert rows == [f"| {c} | {p} | {o} | {v} |" for c, p, o, v in report.rows(summaries)]
    assert lines[lines.index("## Figures") + 2 : lines.index("## Figures") + 5] == [
        "![peg: a](peg/a.png)",
        "![peg: b](peg/b.png)",
        "![grid-peg: g](g.png)",
    ]
    # MERGING.md inside, a level down, its links into its folder
    assert "## Merge study" in lines and "![f](merging/frontier.png)" in lines
    assert "plain" in lines
    assert lines[-2:] == [
        "- **Peg-in-hole** (peg): 2 runs, 2.5 min (4.0 core-min summed over the runs); "
        "per-seed numbers in `peg/summary.json`.",
        "- **Grid on the peg** (grid-peg): 1 runs, 1.1 min (1.0 core-min summed over the runs); "
        "per-seed numbers in `summary.json`.",
    ]
    # all experiments at the asked seeds, not quick: no mode words; no MERGING.md: no section
    (tmp_path / "merging" / "MERGING.md").unlink()
    summaries["grid-peg"]["seeds"] = 2
    text = report.write(tmp_path, summaries, 60.0, 2, False).read_text()
    assert text.splitlines()[2].startswith("Seeds: 2. Wall time: 1.0 min (")
    assert "Merge study" not in text


# -- a run's summary and resume --------------------------------------------------------------


def _results(success: list[int], steps: list[int], cells: list[int]):
    return [SimpleNamespace(success=bool(s), steps=n, cells=c)
            for s, n, c in zip(success, steps, cells)]  # fmt: skip


def test_a_runs_summary_from_its_trials():
    # 250 trials: fails until trial 60, then succeeds every trial but each 10th
    ok = [0] * 60 + [0 if k % 10 == 0 else 1 for k in range(190)]
    steps = [100 + (k % 7) for k in range(250)]
    cells = [5 + k // 50 for k in range(250)]
    s = runs.summarize(None, _results(ok, steps, cells), SimpleNamespace(n_cells=9), 3.5)
    # the first trial whose trailing 100-trial window reaches 90 %, by a plain loop
    first90 = next(t for t in range(100, 251) if sum(ok[t - 100 : t]) >= 90)
    last = ok[-100:]
    assert (
        s
        == {
            "trials": 250,
            "success_last100": sum(last) / 100,
            "solved": True,  # 0.9 exactly: solved
            "first_success": 62,  # trial 61 is k = 0 of the second part: a failure
            "trial_90pct": first90,
            "successes": sum(ok),
            "final_steps": statistics.median(n for n, o in zip(steps[-100:], last) if o),
            "cells": 9,
            "max_cells": 9,
            "total_steps": sum(steps),
            "wall_s": 3.5,
        }
    )


def test_a_run_that_never_succeeds_or_is_short():
    s = runs.summarize(
        None, _results([0] * 120, [7] * 120, [2] * 120), SimpleNamespace(n_cells=2), 0
    )
    assert (s["first_success"], s["trial_90pct"], s["solved"], s["success_last100"]) == (
        -1, -1, False, 0.0)  # fmt: skip
    assert math.isnan(s["final_steps"])
    short = runs.summarize(None, _results([1] * 5, [3] * 5, [4] * 5), SimpleNamespace(n_cells=4), 0)
    # under 100 trials: the last-100 numbers are over what there is; no 100-trial window
    assert (short["success_last100"], short["solved"], short["trial_90pct"]) == (1.0, True, -1)
    empty = runs.summarize(None, [], SimpleNamespace(n_cells=1), 0)
    assert (empty["trials"], empty["success_last100"], empty["solved"], empty["max_cells"]) == (
        0, 0.0, False, 0)  # fmt: skip


def test_a_finished_run_is_read_back_only_with_the_same_settings(tmp_path):
    assert runs.finished_run(tmp_path, trials=10) is None  # nothing there
    (tmp_path / "summary.json").write_text(
        json.dumps({"trials": 10, "setting": {"rho": 0.1}, "x": 1})
    )
    assert runs.finished_run(tmp_path, trials=10, setting={"rho": 0.1}) == {
        "trials": 10, "setting": {"rho": 0.1}, "x": 1, "resumed": True}  # fmt: skip
    assert runs.finished_run(tmp_path, trials=11) is None
    assert runs.finished_run(tmp_path, trials=10, setting={"rho": 0.2}) is None
    assert runs.describe({"success_last100": 0.456, "cells": 12}) == "success 46%, 12 cells"


# -- the sweep's settings and table ----------------------------------------------------------


def test_sweep_settings_are_parsed_and_bad_ones_named():
    assert sweep.parse_sets(["rho=0.01,0.2", "merge_every=100", "bump_rule=self_td"]) == {
        "rho": [0.01, 0.2], "merge_every": [100], "bump_rule": ["self_td"]}  # fmt: skip
    for bad, words in [
        ("rho", "bad --set 'rho': expected name=v1,v2 with a name in "),
        ("rho=", "bad --set 'rho='"),
        ("nonsense=1", "bad --set 'nonsense=1'"),
        ("trials=5", "bad --set 'trials=5'"),  # the budget is --trials
        ("rho=x", "--set rho: 'x' is not a number"),
        ("merge_every=1.5", "--set merge_every: '1.5' is not a number"),
        ("bump_rule=nope", "--set bump_rule: "),
        ("rho=-1", "--set rho: "),
        ("kind=dqn", "--set kind: kind must be one of tdavq, grid, tiles; got 'dqn'"),
        ("tile_cells=-1", "--set tile_cells: "),
        ("tile_cells=x", "--set tile_cells: 'x' is not a number"),
    ]:
        with pytest.raises(ValueError) as e:
            sweep.parse_sets([bad])
        assert str(e.value).startswith(words), (bad, str(e.value))
    assert "bump_penalty" in sweep.SWEEPABLE and "goal_reward" in sweep.SWEEPABLE
    assert "workspace" not in sweep.SWEEPABLE  # a task setting that is not a reward


def test_sweep_labels_and_configs():
    assert sweep.label({"rho": 0.05, "merge_every": 100, "bump_rule": "redraw"}) == (
        "rho=0.05,merge_every=100,bump_rule=redraw")  # fmt: skip
    assert sweep.label({"rho": 1e-5}) == "rho=1e-05" and sweep.label({}) == ""
    base = sweep.run_config.load("open_maze")
    cfg = sweep.sweep_config(
        "open_maze", {"rho": 0.3, "merge_every": 7, "bump_penalty": -2.0}, None
    )
    assert (cfg.learner.rho, cfg.merge_every, cfg.task.bump_penalty) == (0.3, 7, -2.0)
    assert cfg.trials == base.trials
    half = sweep.sweep_config("open_maze", {}, base.trials // 2)
    assert half.trials == base.trials // 2
    # ε decays over the same share of the budget
    want = max(1, round(base.learner.epsilon_decay_trials * (base.trials // 2) / base.trials))
    assert half.learner.epsilon_decay_trials == want
    assert sweep.sweep_config("open_maze", {}, 1).learner.epsilon_decay_trials == 1


def test_the_learner_kind_and_the_tile_size_are_sweep_axes(tiny):
    """``kind`` picks the learner (the task file's grid sets its cells and the tile coder's
    box), ``tile_cells`` the tile width in grid cells; each refused where it cannot apply."""
    assert sweep.parse_sets(["kind=grid,tiles", "tile_cells=2,5"]) == {
        "kind": ["grid", "tiles"], "tile_cells": [2.0, 5.0]}  # fmt: skip
    # (a bad kind or tile_cells is refused with the other bad --set values, above)
    base = sweep.run_config.load("critical_maze")
    assert base.learner_kind == "tdavq"
    cfg = sweep.sweep_config("critical_maze", {"kind": "grid", "gamma": 0.99}, None)
    assert (cfg.learner_kind, cfg.learner.gamma) == ("grid", 0.99)
    assert type(cfg.make_agent(0)).__name__ == "GridLearner"
    cell = base.grid["cell"]  # the task file's: 0.5 m
    assert cell == (0.5, 0.5)
    t = sweep.sweep_config("critical_maze", {"kind": "tiles", "tile_cells": 5.0}, None)
    assert t.tiles["tile"] == (2.5, 2.5)
    agent = t.make_agent(0)
    assert type(agent).__name__ == "TileSarsa"
    # 2.5 m tiles over the box, in scaled units: the coder's tile is 2.5 / scale
    np.testing.assert_allclose(agent.coder.tile, np.array([2.5, 2.5]) / base.learner.scale)
    plain = sweep.sweep_config("critical_maze", {"kind": "tiles"}, None)
    assert plain.tiles == base.tiles  # no tile_cells: the task file's tiles
    with pytest.raises(ValueError, match="tile_cells applies to kind=tiles, not grid"):
        sweep.sweep_config("critical_maze", {"kind": "grid", "tile_cells": 2.0}, None)
    with pytest.raises(ValueError, match="tile_cells applies to kind=tiles, not tdavq"):
        sweep.sweep_config("critical_maze", {"tile_cells": 2.0}, None)
    with pytest.raises(ValueError, match="kind=grid needs the task file's grid: low, high, cell"):
        sweep.sweep_config(tiny, {"kind": "grid"}, None)  # its file has no grid section
    assert sweep.sweep_config(tiny, {"tile_cells": 0.0}, None).learner_kind == "tdavq"


def test_median_range_leaves_out_what_was_not_measured():
    assert sweep.median_range([1, 2, 4], "{:.0f}") == "2 (1–4)"
    assert sweep.median_range([3.0, 3.0], "{:.2f}") == "3.00"
    assert sweep.median_range([math.nan, None, 2.0], "{:.1f}") == "2.0"
    assert sweep.median_range([math.nan], "{:.1f}") == "–"


def test_the_sweep_table_has_a_row_per_setting_and_the_failures(tmp_path, monkeypatch):
    drawn = {}
    monkeypatch.setattr(sweep.plots, "spread", lambda points, fig, *a: drawn.update(points))
    a, b, c = {"rho": 0.1}, {"rho": 0.2}, {"rho": 0.3}

    def rec(st, seed, ok, cells, **kw):
        return {"setting": st, "seed": seed, "trials": 40, "solved": ok, "cells": cells,
                "success_last100": 0.95 if ok else 0.5, "final_steps": 20 + seed,
                "max_cells": cells + 5, **kw}  # fmt: skip

    results = [rec(a, 0, True, 10), rec(a, 1, False, 14), rec(b, 0, True, 8)]
    failed = [{"run": "rho=0.3 seed 0", "error": "RuntimeError: boom"}]
    path = sweep.write_sweep(tmp_path, "peg_in_hole", [a, b, c], results, failed, 2, 90.0)
    lines = path.read_text().splitlines()
    assert lines[0] == "# Sweep on peg_in_hole"
    assert lines[2].startswith("2 seeds per setting, 40 trials each; wall time 1.5 min.")
    assert lines[4] == "| setting | solved | last-100 success | final steps | cells | peak cells |"
    assert lines[6] == "| rho=0.1 | 1/2 | 0.72 (0.50–0.95) | 20 (20–21) | 12 (10–14) | 17 (15–19) |"
    assert lines[7] == "| rho=0.2 | 1/1 | 0.95 | 20 | 8 | 13 |"
    assert not any(ln.startswith("| rho=0.3") for ln in lines)  # no finished run: no row
    assert lines[9:12] == [
        "Runs that failed (their error):",
        "",
        "- rho=0.3 seed 0: RuntimeError: boom",
    ]
    assert "![sweep](sweep.png)" in lines
    assert drawn == {"rho=0.1": ([10, 14], [0.95, 0.5]), "rho=0.2": ([8], [0.95])}
    # a maze's runs add the greedy columns; the task file's own settings have a name
    maze = [rec({}, 0, True, 10, greedy_stretch=1.1, cells_on_path=7)]
    lines = (
        sweep.write_sweep(tmp_path, "open_maze", [{}], maze, [], 1, 6.0).read_text().splitlines()
    )
    assert lines[4].endswith("| peak cells | greedy path / shortest | cells on the greedy path |")
    assert lines[5] == "|---|---|---|---|---|---|---|---|"
    assert lines[6] == "| task file defaults | 1/1 | 0.95 | 20 | 10 | 15 | 1.10 | 7 |"
    assert "failed" not in "\n".join(lines)
    assert "?" in sweep.write_sweep(tmp_path, "x", [{}], [], [], 1, 0).read_text().splitlines()[2]


# -- the backend, in this process's pool -----------------------------------------------------


def _echo(x: int) -> dict:
    if x < 0:
        raise KeyError(x)
    return {"x": x}


def test_the_backend_runs_costliest_first_and_reports_errors(capsys):
    with pytest.raises(ValueError, match="backend must be one of local, ray; got 'slurm'"):
        execute([], "slurm")
    assert execute([], "local") == []
    rs = [Run(f"r{c}", _echo, (c,), cost=c) for c in (1, 5, 3)] + [Run("bad", _echo, (-1,), 4)]
    done = execute(rs, "local", 1, label="test runs", describe=lambda r: f"x is {r['x']}")
    # one worker: completion order is submission order, the costliest first
    assert done == [{"x": 5}, {"run": "bad", "error": "KeyError: -1"}, {"x": 3}, {"x": 1}]
    err = capsys.readouterr().err
    assert "[1/4] r5: x is 5" in err and "[2/4] bad: FAILED: KeyError: -1" in err
    assert "[4/4] r1: x is 1" in err
    assert execute(rs[:1], "local", 2, progress=False) == [{"x": 1}]
    assert "[1/1]" not in capsys.readouterr().err


# -- word for word: what a reader of REPORT.md and SWEEP.md sees ---------------------------------


def test_the_notes_word_for_word():
    grid = [{"variant": "grid", "seed": 0, "successes": 2}]
    peg = [{"variant": "tdavq", "trial_90pct": t} for t in (3000, 4001, 9000)]
    summaries = {
        "fig6": {"runs": [*_fig6([60, 130], [200, 120]), {"variant": "faithful", "seed": 0}]},
        "grid-maze": {"runs": grid},
        "peg": {"runs": peg},
    }
    assert report.notes(summaries) == [
        "Cell counts: ours stay near 160 without merging (paper: 204) and 95 with it (paper: just "
        "over 90), 41 % fewer where the paper has 56 % fewer. Codewords are appended only where "
        "the reward varies inside a cell, and with our rewards (goal +1, bump −0.5, nothing else) "
        "that is along walls, the barrier and the opening: the partition is coarse from the "
        "start, so merging has less to remove; in 1 of 2 seeds it even ends with more cells. How "
        "much it removes depends on ρ: see the merge frontier below. Both learn equally well, as "
        "the paper says.",
        "The paper-faithful reading (every ambiguity literal) never gets beyond one cell: with the "
        "signed χ test no penalty ever splits, and with the `hold` bump rule the first bump "
        "repeats until the step limit. Its numbers stay in the table.",
        "The uniform grid does reach the goal line a few times in 10,000 trials (random-walk luck "
        "while ε is near 1, as the issue predicted) but never learns to: no seed is solved. The "
        "grid used the same Fig. 3 TD rule and parameters as TD-AVQ.",
        "Peg-in-hole: ours reaches 90 % success earlier than the paper's ~8000 trials (median "
        "trial 4001), helped by the 0.2-unit clearance and the 1-unit chamfer (the paper's "
        "clearance is zero).",
    ]
    # equal cells in a seed is not "more"; merge runs without no-merge runs: no cell note
    (cells,) = report.notes({"fig6": {"runs": _fig6([120, 60], [120, 200])}})
    assert "even ends" not in cells
    assert report.notes({"fig6": {"runs": _fig6([60], [])}}) == []
    assert report.notes({"fig6": {"runs": _fig6([], [60])}}) == []


def _fig5_runs():
    """Two seeds of both fig5 variants with the Fig. 5b keys (rows and notes from fig5b)."""

    def rec(variant, k, trials):
        r = {"variant": variant, "seed": k, "trials": trials, "cells_before_extension": 20 + k,
             "cells_after_extension": 25 + k, "greedy_reach": 0.9, "lattice_states": 120,
             "extension_trials": 10}  # fmt: skip
        for rp in ("", "learner_"):
            r[f"{rp}failed_before"], r[f"{rp}failed_after"] = 3 + k, 1
            r[f"control_{rp}failed_after"], r[f"{rp}new_codewords_in_failed"] = 2, 1
        return r

    return [rec("tdavq", k, 300) for k in range(2)] + [rec("early", k, 50) for k in range(2)]


def test_the_open_maze_brings_the_fig5b_rows_and_notes_of_both_variants():
    from tdavq_ros.experiments import fig5b

    f5 = _fig5_runs()
    s = {"fig5": {"runs": f5}}
    by = {v: [r for r in f5 if r["variant"] == v] for v in ("tdavq", "early")}
    assert report.rows(s)[3:] == fig5b.report_rows(by) and len(report.rows(s)) == 3 + 4
    assert report.notes(s) == fig5b.report_notes(by) and len(report.notes(s)) == 2


def test_the_report_file_word_for_word(tmp_path):
    peg = [{"variant": "tdavq", "seed": 0, "success_last100": 1.0, "final_steps": 50.0,
            "trial_90pct": 400, "cells": 20, "wall_s": 90.0}]  # fmt: skip
    summaries = {"peg": {"title": "Peg-in-hole", "runs": peg, "wall_s": 120.0, "seeds": 1}}
    (tmp_path / "peg").mkdir()
    (tmp_path / "peg" / "fig11.png").write_text("x")
    (tmp_path / "merging").mkdir()
    (tmp_path / "merging" / "MERGING.md").write_text("# Merge study\n\n![f](frontier.png)\n")
    text = report.write(tmp_path, summaries, 300.0, 1, False).read_text()
    assert text == (
        "# TD-AVQ reproduction report\n"
        "\n"
        "Seeds: 1. Wall time: 5.0 min (1.5 core-min summed over the runs). Ours: median "
        "(min–max) over seeds.\n"
        "\n"
        "| claim | paper | ours | agrees? |\n"
        "|---|---|---|---|\n"
        "| Peg-in-hole: success over the last 100 trials (Fig. 12) | > 95 % | 100 % | yes |\n"
        "| Peg-in-hole: steps to insertion at the end (Fig. 11) | < 100 | 50 | yes |\n"
        "| Peg-in-hole: trial at which 100-trial success first reaches 90 % | about 8000 | 400 "
        "|  |\n"
        "| Peg-in-hole: cells | – | 20 |  |\n"
        "\n"
        "## Figures\n"
        "\n"
        "![peg: fig11](peg/fig11.png)\n"
        "\n"
        "## Where ours differs, and why\n"
        "\n"
        "- Peg-in-hole: ours reaches 90 % success earlier than the paper's ~8000 trials (median "
        "trial 400), helped by the 0.2-unit clearance and the 1-unit chamfer (the paper's "
        "clearance is zero).\n"
        "\n"
        "## Merge study\n"
        "\n"
        "![f](merging/frontier.png)\n"
        "\n"
        "## Per experiment\n"
        "\n"
        "- **Peg-in-hole** (peg): 1 runs, 2.0 min (1.5 core-min summed over the runs); per-seed "
        "numbers in `peg/summary.json`.\n"
    )
    # an experiment with fewer seeds than asked says so; one without "seeds" has the asked ones
    summaries["grid-peg"] = {"title": "G", "runs": [], "wall_s": 0.0}
    text = report.write(tmp_path, summaries, 60.0, 3, True).read_text().splitlines()[2]
    assert text.startswith("Seeds: 3 per experiment (peg: 1) (quick mode: fewer trials, numbers "
                           "not comparable). Wall time: 1.0 min (")  # fmt: skip
    assert report._solved([]) == "n/a"


def test_the_sweep_file_word_for_word(tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr(sweep.plots, "spread", lambda *a: drawn.append(a))
    st = {"rho": 0.1}
    results = [{"setting": st, "seed": s, "trials": 40, "solved": s == 0, "cells": 10 + s,
                "success_last100": 0.9, "final_steps": 20.0, "max_cells": 15,
                "greedy_stretch": 1.25 if s else math.nan, "cells_on_path": 7}
               for s in range(2)]  # fmt: skip
    path = sweep.write_sweep(tmp_path, "open_maze", [st], results, [], 2, 120.0)
    assert path == tmp_path / "SWEEP.md"
    assert path.read_text() == (
        "# Sweep on open_maze\n"
        "\n"
        "2 seeds per setting, 40 trials each; wall time 2.0 min. Solved: success >= 90 % over a "
        "seed's last 100 trials. Medians over seeds (min–max).\n"
        "\n"
        "| setting | solved | last-100 success | final steps | cells | peak cells | greedy path / "
        "shortest | cells on the greedy path |\n"
        "|---|---|---|---|---|---|---|---|\n"
        "| rho=0.1 | 1/2 | 0.90 | 20 | 10 (10–11) | 15 | 1.25 | 7 |\n"
        "\n"
        "![sweep](sweep.png)\n"
        "\n"
    )
    assert drawn == [({"rho=0.1": ([10, 11], [0.9, 0.9])}, tmp_path / "sweep.png",
                      "open_maze: cells against success, one point per setting",
                      "cells at the end", "success over the last 100 trials")]  # fmt: skip
    # runs without the greedy numbers (a peg sweep): no greedy columns
    del results[0]["greedy_stretch"], results[1]["greedy_stretch"], results[0]["cells_on_path"]
    del results[1]["cells_on_path"]
    row = sweep.write_sweep(tmp_path, "x", [st], results, [], 2, 0.0).read_text()
    assert "| rho=0.1 | 1/2 | 0.90 | 20 | 10 (10–11) | 15 |\n" in row  # not a maze: no columns


# -- a sweep and its runs, in this process (the backend replaced by a plain loop) --------------

TINY = """
tdavq_sim:
  ros__parameters:
    world: open_maze
    unit: 0.5
    size: [4.0, 3.0]
    walls: [2.0, 2.0, 3.0, 3.0]
    goal: [3.0, 0.0, 4.0, 3.0]
    start: [0.0, 0.0, 1.0, 3.0]
    step: 1.0
    max_steps: 30
tdavq_planner:
  ros__parameters:
    task: {kind: maze, unit: 0.5, step: 1.0, goal: [3.0, 0.0, 4.0, 3.0],
           workspace: [0.0, 0.0, 4.0, 3.0]}
    learner: {chi: 0.4, delta: 1.5, alpha: 0.3, gamma: 0.9, lam: 0.8, epsilon_start: 1.0,
              epsilon_end: 0.1, epsilon_decay_trials: 20}
    run: {trials: 20, max_steps: 30}
"""


@pytest.fixture
def tiny(tmp_path):
    f = tmp_path / "tiny.yaml"
    f.write_text(TINY)
    return str(f)


def test_a_run_trains_into_its_folder_and_its_summary_reads_it_back(tiny, tmp_path):
    import csv

    from tdavq_ros.core import load
    from tdavq_ros.training.runner import greedy_rollout, learner_rollout

    cfg = runs.run_config.load(tiny)
    seen = {}

    def after(cfg_, agent, world, d):
        seen.update(agent=agent, world=world, d=d, starts=list(world.starts))
        # the maze extras, recomputed here from the rollouts of every start
        task, n = cfg_.make_task(), 4 * len(world.starts) + 200
        g = [greedy_rollout(world, task, agent, n, options={"start": s}) for s in world.starts]
        lr = [learner_rollout(world, task, agent, n, options={"start": s})[0] for s in world.starts]
        seen.update(greedy=g, learner=lr)
        return {"extra": 1}

    d = tmp_path / "run"
    s = runs.train_run(cfg, 3, d, after)
    # the runner's own run of seed 3, every trial the same
    from tdavq_ros.training.runner import train

    _, ref = train(cfg, seed=3, out=tmp_path / "ref", save_every=2)
    assert [(r.steps, r.success) for r in ref] == [
        (int(r["steps"]), bool(int(r["success"]))) for r in csv.DictReader(open(d / "metrics.csv"))
    ]
    rows = list(csv.DictReader(open(d / "metrics.csv")))
    assert len(rows) == 20 == s["trials"] and s["extra"] == 1 and seen["d"] == d
    assert s["cells"] == load(d / "checkpoint.npz").n_cells
    assert s["successes"] == sum(int(r["success"]) for r in rows)
    assert s["wall_s"] > 0.0 and seen["world"]._cid == -1  # the world is closed afterwards
    reached = [ok for ok, _, _ in seen["greedy"]]
    assert s["greedy_reach"] == pytest.approx(sum(reached) / len(reached))
    assert s["learner_reach"] == pytest.approx(sum(seen["learner"]) / len(seen["learner"]))
    w, agent = seen["world"], seen["agent"]
    done = [(st, n, p) for st, (ok, n, p) in zip(seen["starts"], seen["greedy"]) if ok]
    assert len(done) >= 2  # the tiny room is learnt: the stretch below means something
    stretch = [n / max(w.shortest_path(st), 1) for st, n, _ in done]
    assert s["greedy_stretch"] == pytest.approx(statistics.median(stretch))
    assert s["cells_on_path"] == statistics.median(
        len({agent.cell_of(q) for q in p}) for _, _, p in done
    )
    # every free lattice point of the 4 x 3 maze: 12 centres, one of them, (2.5, 2.5), in the wall
    assert s["lattice_states"] == 11
    assert "greedy_reach" not in runs.train_run(
        runs.run_config.load("peg_in_hole").replace(trials=1, max_steps=3), 0, tmp_path / "peg"
    )  # fmt: skip  (the maze extras: mazes only)


def test_a_sweep_runs_every_setting_and_seed_and_resumes(tiny, tmp_path, monkeypatch):
    calls = []

    def in_process(rs, backend, jobs, address, label, describe):
        calls.append(([r.key for r in rs], backend, jobs, address, label))
        out = [r.fn(*r.args) for r in rs]
        assert describe is runs.describe
        return out

    monkeypatch.setattr(sweep, "execute", in_process)
    monkeypatch.setattr(sweep.plots, "spread", lambda *a: None)
    out = tmp_path / "sw"
    axes = {"rho": [0.05, 0.3], "bump_penalty": [-1.0]}
    path = sweep.run_sweep(tiny, axes, 2, out, trials=6, jobs=3, backend="ray", address="a:1")
    assert path == out / "SWEEP.md"
    keys = [f"rho={r:g},bump_penalty=-1 seed {s}" for r in (0.05, 0.3) for s in range(2)]
    assert calls == [(keys, "ray", 3, "a:1", "sweep")]
    for rho in ("0.05", "0.3"):
        for s in range(2):
            d = out / f"rho={rho},bump_penalty=-1" / f"seed{s}"
            saved = json.loads((d / "summary.json").read_text())
            assert saved["seed"] == s and saved["trials"] == 6
            assert saved["setting"] == {"rho": float(rho), "bump_penalty": -1.0}
            assert saved["label"] == f"rho={rho},bump_penalty=-1"
            assert (d / "metrics.csv").exists() and (d / "checkpoint.npz").exists()
    done = json.loads((out / "sweep.json").read_text())
    assert len(done) == 4 and not any(r.get("resumed") for r in done)
    table = path.read_text()
    assert "| rho=0.05,bump_penalty=-1 | " in table and "| rho=0.3,bump_penalty=-1 | " in table
    written = {f: f.stat().st_mtime_ns for f in out.glob("*/seed*/*")}
    sweep.run_sweep(tiny, axes, 2, out, trials=6, resume=True)
    assert all(r["resumed"] for r in json.loads((out / "sweep.json").read_text()))
    assert {f: f.stat().st_mtime_ns for f in out.glob("*/seed*/*")} == written
    # a different budget is not the same run: trained again
    sweep.run_sweep(tiny, {"rho": [0.05]}, 1, out / "b", trials=5, resume=True)
    sweep.run_sweep(tiny, {"rho": [0.05]}, 1, out / "b", trials=4, resume=True)
    assert json.loads((out / "b" / "sweep.json").read_text())[0]["trials"] == 4
    assert "resumed" not in json.loads((out / "b" / "sweep.json").read_text())[0]
    # no axes: one run of the task file's settings, in "defaults"; quick: 30 trials
    calls.clear()
    sweep.run_sweep(tiny, {}, 1, out / "q", quick=True)
    assert calls[0][0] == ["defaults seed 0"]
    assert (
        json.loads((out / "q" / "defaults" / "seed0" / "summary.json").read_text())["trials"] == 30
    )


def test_a_bad_sweep_stops_before_any_run(tiny, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep, "execute", lambda *a, **k: pytest.fail("a run started"))
    with pytest.raises(FileNotFoundError):
        sweep.run_sweep(tmp_path / "none.yaml", {}, 1, tmp_path / "o")
    with pytest.raises(ValueError) as e:
        sweep.run_sweep(tiny, {"rho": [0.1], "merge_every": [-5]}, 1, tmp_path / "o")
    assert str(e.value).startswith("--set merge_every: ") and "-5" in str(e.value)
    with pytest.raises(ValueError) as e:
        sweep.run_sweep(tiny, {"trials": [5]}, 1, tmp_path / "o")
    assert str(e.value).startswith("cannot sweep 'trials': the settings are ")
    assert not (tmp_path / "o").exists()


def test_a_partition_plot_gets_paths_from_starts_of_the_region(tiny, monkeypatch):
    from tdavq_ros.training.runner import train

    got = {}
    monkeypatch.setattr(runs.plots, "partition", lambda *a, **k: got.update(args=a, kw=k))
    cfg = runs.run_config.load(tiny)
    world = cfg.make_world()
    agent, _ = train(cfg, seed=0, world=world, trials=5)
    runs.plot_partition(cfg, agent, world, Path("p.png"), "t", n_paths=4, marks=[(1, 2)])
    a_agent, a_world, a_path, title, dirs, unit, paths = got["args"]
    assert (a_agent, a_world, a_path, title, unit) == (agent, world, Path("p.png"), "t", 0.5)
    assert dirs == cfg.make_task().directions and got["kw"] == {"marks": [(1, 2)]}
    assert len(paths) == 4
    # each from a start of the region drawn by a generator seeded 0 (metres)
    g = np.random.default_rng(0)
    for p in paths:
        x, y = world.starts[int(g.integers(len(world.starts)))]
        assert p[0] == (x * 0.5, y * 0.5)
    runs.plot_partition(cfg, agent, world, Path("p.png"), "t")
    assert len(got["args"][6]) == 3 and got["kw"] == {"marks": ()}  # three paths by default
    world.close()
    # the peg has no start lattice: path k starts where the rollout's own reset puts it after
    # reset(seed=100 + k), the next draw of that seeded stream
    pcfg = runs.run_config.load("peg_in_hole").replace(trials=1, max_steps=5)
    pworld = pcfg.make_world()
    pagent, _ = train(pcfg, seed=0, world=pworld, trials=1)
    runs.plot_partition(pcfg, pagent, pworld, Path("q.png"), "peg", n_paths=2)
    starts = [p[0] for p in got["args"][6]]
    for k, first in enumerate(starts):
        pworld.reset(seed=100 + k)
        obs, _ = pworld.reset()
        assert first == (float(obs["pose"][0]), float(obs["pose"][1]))
    pworld.close()


def _parent() -> dict:
    import os

    return {"ppid": os.getppid()}


def test_the_local_pools_workers_fork_from_a_clean_server_not_from_the_caller():
    """forkserver: a worker's parent is the fork server, not this process (which may hold a
    Ray driver's or a writer's threads, half-copied by a plain fork)."""
    import os

    (done,) = execute([Run("p", _parent)], "local", 1, progress=False)
    assert done["ppid"] != os.getpid()


# -- the edges the mutation run found untested --------------------------------------------------

KNOWN = ", ".join(sorted(sweep.SWEEPABLE))


def test_sweep_messages_word_for_word():
    for bad, message in [
        ("trials=5", f"bad --set 'trials=5': expected name=v1,v2 with a name in {KNOWN}"),
        ("rho=-1", "--set rho: rho must be >= 0.0, got -1.0"),
        ("rho=0.1=2", "--set rho: '0.1=2' is not a number"),  # split at the first '='
    ]:
        with pytest.raises(ValueError) as e:
            sweep.parse_sets([bad])
        assert str(e.value) == message
    with pytest.raises(ValueError) as e:
        sweep.checked("trials", 5)
    assert str(e.value) == f"cannot sweep 'trials': the settings are {KNOWN}"
    assert "alpha, bump_penalty, bump_rule" in KNOWN  # sorted, comma-separated


@pytest.mark.parametrize(
    "cells, verdict",
    [([112, 112], "close"), ([113, 113], "fewer cells"), ([68, 68], "close"),
     ([67, 67], "fewer cells")],
)  # fmt: skip
def test_the_merge_rows_have_the_papers_numbers_and_judge_within_a_quarter_of_90(cells, verdict):
    rs = [{"variant": "merge", "seed": k, "cells": c, "solved": True, "greedy_stretch": 1.0,
           "cells_on_path": 15, "max_cells": 200} for k, c in enumerate(cells)]  # fmt: skip
    got = table({"fig6": {"runs": rs}})
    assert got["Critical maze with merging: cells after 5000 trials (Figs. 6, 7)"] == (
        "just over 90", stat(cells), verdict)  # fmt: skip
    assert got["Critical maze with merging: seeds solved (≥ 90 % over last 100)"][0] == "solved"
    assert got["Critical maze: cells visited on the greedy path"][0] == "about 15"
    assert got["Critical maze: peak cells before merging brings them down (Fig. 7)"][0] == (
        "about 200")  # fmt: skip


def test_the_grid_maze_at_exactly_1200_states_is_the_same():
    g = [{"variant": "grid", "seed": 0, "cells": 1200, "successes": 0, "solved": False,
          "first_success": -1}]  # fmt: skip
    assert (
        table({"grid-maze": {"runs": g}})["Uniform grid on the critical maze: states"][2] == "same"
    )


def test_more_edges_of_the_notes_and_the_times(tmp_path):
    (cells,) = report.notes({"fig6": {"runs": _fig6([60], [200])}})
    assert "70 % fewer where the paper has 56 % fewer" in cells  # 1 - 60/200, not 70.7
    assert report._core_time([{}] * 30) == " (0.0 core-min summed over the runs)"
    s = {n: {"title": n, "runs": [], "wall_s": 600.0, "seeds": 1} for n in ("peg", "grid-peg")}
    text = report.write(tmp_path, s, 600.0, 2, False).read_text()
    assert "Seeds: 2 per experiment (peg: 1, grid-peg: 1). Wall time: 10.0 min" in text
    assert "- **peg** (peg): 0 runs, 10.0 min (0.0 core-min summed over the runs)" in text


def test_a_hundred_trials_make_one_window():
    ok = [1] * 95 + [0] * 5
    s = runs.summarize(None, _results(ok, [9] * 100, [3] * 100), SimpleNamespace(n_cells=3), 0)
    assert s["trial_90pct"] == 100


def test_the_sweep_file_edges(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep.plots, "spread", lambda *a: None)
    a, b, c = {"rho": 0.1}, {"rho": 0.2}, {"rho": 0.3}
    rec = {"setting": c, "seed": 0, "trials": 5, "solved": True, "cells": 4,
           "success_last100": 1.0, "final_steps": 3.0, "max_cells": 4}  # fmt: skip
    failed = [{"run": "rho=0.1 seed 0", "error": "E: x"}]
    lines = sweep.write_sweep(tmp_path, "peg", [a, b, c], [rec], failed, 1, 600.0)
    lines = lines.read_text().splitlines()
    assert lines[2].startswith("1 seeds per setting, 5 trials each; wall time 10.0 min.")
    assert lines[5] == "|---|---|---|---|---|---|"  # not a maze: no greedy columns
    assert lines[6].startswith("| rho=0.3 | ")  # after two settings with no finished run
    assert lines[7:11] == ["", "Runs that failed (their error):", "", "- rho=0.1 seed 0: E: x"]
    empty = sweep.write_sweep(tmp_path, "peg", [a], [], [], 1, 0.0).read_text().splitlines()
    assert empty[2].startswith("1 seeds per setting, ? trials each;")


def test_a_sweeps_runs_are_the_seeds_own_and_resume_only_the_same_setting(tiny, tmp_path,
                                                                          monkeypatch):  # fmt: skip
    import csv

    calls = []

    def in_process(rs, backend, jobs, address, label, describe):
        calls.append(backend)
        out = []
        for r in rs:
            if "seed 1" in r.key:  # a run that fails on its worker
                out.append({"run": r.key, "error": "RuntimeError: planted"})
            else:
                out.append(r.fn(*r.args))
        return out

    monkeypatch.setattr(sweep, "execute", in_process)
    monkeypatch.setattr(sweep.plots, "spread", lambda *a: None)
    out = tmp_path / "a" / "sweep"  # its parent does not exist yet
    path = sweep.run_sweep(tiny, {"rho": [0.1]}, 2, out)
    assert calls == ["local"]
    lines = path.read_text().splitlines()
    assert lines[0] == f"# Sweep on {tiny}"
    # the task file's 20 trials (not quick's 30), wall time of seconds
    assert lines[2].startswith("2 seeds per setting, 20 trials each; wall time 0.")
    assert "- rho=0.1 seed 1: RuntimeError: planted" in lines
    d = out / "rho=0.1" / "seed0"
    direct = runs.train_run(runs.run_config.load(tiny), 0, tmp_path / "direct")
    rows = lambda f: [(r["steps"], r["success"]) for r in csv.DictReader(open(f))]  # noqa: E731
    assert rows(d / "metrics.csv") == rows(tmp_path / "direct" / "metrics.csv")  # seed 0's own
    assert direct["wall_s"] < 120.0
    # called again without resume: trained again
    mtime = (d / "metrics.csv").stat().st_mtime_ns
    sweep.run_sweep(tiny, {"rho": [0.1]}, 1, out)
    assert (d / "metrics.csv").stat().st_mtime_ns != mtime
    # a setting that prints the same (rho=0.1000001 is "rho=0.1") is not the same run
    sweep.run_sweep(tiny, {"rho": [0.1000001]}, 1, out, resume=True)
    saved = json.loads((d / "summary.json").read_text())
    assert saved["setting"] == {"rho": 0.1000001} and "resumed" not in saved
