"""The paper's experiments and the report, end to end in quick mode.

The report's numbers are checked against values derived without the report code: the grid's
state count from the task file's grid spec, cell counts from the saved checkpoints, success
rates from the per-trial metrics.csv read with the csv module.
"""

import csv
import math
import re
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tdavq_ros.core import load
from tdavq_ros.experiments import report
from tdavq_ros.experiments.paper import EXPERIMENTS
from tdavq_ros.experiments.report import load_summaries
from tdavq_ros.training import run_config

TDAVQ = str(Path(sys.executable).parent / "tdavq")


def _report_rows(text: str) -> dict[str, tuple[str, str]]:
    rows = {}
    for line in text.splitlines():
        parts = [p.strip() for p in line.strip().strip("|").split("|")]
        if len(parts) == 4 and parts[0] not in ("claim", "---"):
            rows[parts[0]] = (parts[2], parts[3])
    return rows


def _grid_states(task: str) -> int:
    g = run_config.load(task).grid
    return int(np.prod([round((h - lo) / c) for lo, h, c in zip(g["low"], g["high"], g["cell"])]))


def _success_last100(path) -> float:
    ok = [int(r["success"]) for r in csv.DictReader(open(path))]
    return sum(ok[-100:]) / len(ok[-100:])


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """One `tdavq reproduce --quick --seeds 1` for the module (it runs every experiment)."""
    tmp_path = tmp_path_factory.mktemp("reproduce")
    cwd, out = tmp_path / "cwd", tmp_path / "a" / "r"
    cwd.mkdir()
    cmd = [TDAVQ, "reproduce", "--quick", "--seeds", "1", "--out", str(out)]
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900)
    return {"tmp": tmp_path, "cwd": cwd, "out": out, "cmd": cmd, "first": p}


def test_reproduce_cli_writes_only_under_out_and_resumes_to_the_same_report(reproduced):
    """`tdavq reproduce` end to end: every experiment's runs (variants x seeds) under --out and
    nothing anywhere else (not in the working folder, not beside --out); a second call with
    --resume reads every run back and writes the same report (wall times aside)."""
    tmp_path, cwd, out, cmd = (reproduced[k] for k in ("tmp", "cwd", "out", "cmd"))
    p = reproduced["first"]
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Warning" not in p.stderr, p.stderr
    assert list(cwd.iterdir()) == [] and list((tmp_path / "a").iterdir()) == [out]
    # fig5: tdavq + early; fig6: merge, no-merge, faithful; one variant each for the rest
    variants = {"fig5": 2, "fig6": 3, "grid-maze": 1, "peg": 1, "grid-peg": 1}
    assert sorted(x.name for x in out.iterdir()) == sorted([*variants, "REPORT.md"])
    for name, n in variants.items():
        runs = sorted(out.glob(f"{name}/*/seed0/metrics.csv"))
        assert len(runs) == n, name
    first = (out / "REPORT.md").read_text()
    for name, n in variants.items():
        assert f"({name}): {n} runs," in first
    written = {f: f.stat().st_mtime_ns for f in out.glob("*/*/seed0/*")}
    p2 = subprocess.run([*cmd, "--resume"], cwd=cwd, capture_output=True, text=True, timeout=600)
    assert p2.returncode == 0, p2.stdout + p2.stderr
    # read back, not re-run: no run's files were written again
    assert {f: f.stat().st_mtime_ns for f in out.glob("*/*/seed0/*")} == written

    def no_times(text: str) -> str:
        text = re.sub(r"[0-9.]+ min( for this invocation)?", "X min", text)
        return re.sub(r"\([0-9.]+ core-min summed over the runs[^)]*\)", "(T)", text)

    def core_min(text: str) -> list[str]:
        return re.findall(r"\(([0-9.]+) core-min summed", text)

    second = (out / "REPORT.md").read_text()
    assert "X min" in no_times(first)
    assert no_times(second) == no_times(first)
    # the runs' own times, read back, are what the report states they cost; the invocation
    # that read them back says so (every run of every experiment, and in the header)
    assert core_min(second) == core_min(first) and len(core_min(first)) == 1 + len(variants)
    assert "read back" not in first
    for name, n in variants.items():
        assert f"{n} of {n} read back from an earlier invocation with --resume" in second, name
    total = sum(variants.values())
    assert f"{total} of {total} read back" in second.splitlines()[2]


def test_every_experiment_quick_smoke_writes_csv_figures_and_report(reproduced):
    tmp_path = reproduced["out"]  # the experiments' folders of the reproduce run
    summaries = load_summaries(tmp_path, list(EXPERIMENTS))
    for name in EXPERIMENTS:
        for r in summaries[name]["runs"]:
            d = tmp_path / name / r["variant"] / "seed0"
            assert (d / "metrics.csv").stat().st_size > 0 and (d / "checkpoint.npz").exists()
        assert list((tmp_path / name).glob("*.png")), name
    rep = tmp_path / "REPORT.md"  # tdavq reproduce's own report
    rows = _report_rows(rep.read_text())

    # 50 x 30 cells of 0.5 m over 25 m x 15 m; the peg grid from its five axes
    assert _grid_states("critical_maze") == 1500
    assert rows["Uniform grid on the critical maze: states"] == ("1500", "same")
    peg_states = _grid_states("peg_in_hole")
    assert rows["Fixed grid on peg-in-hole: states"][0] == f"{peg_states:,}"

    # cells: one seed, so the row is exactly that run's final codebook size
    for variant, label in (("merge", "with merging"), ("no-merge", "without merging")):
        cells = load(tmp_path / "fig6" / variant / "seed0" / "checkpoint.npz").n_cells
        claim = f"Critical maze {label}: cells after 5000 trials (Figs. 6, 7)"
        assert rows[claim][0] == str(cells), claim
    cells5 = load(tmp_path / "fig5" / "tdavq" / "seed0" / "checkpoint.npz").n_cells
    assert rows["Open maze: cells after the first trials (Fig. 5a)"][0] == str(cells5)

    # success rates from the per-trial log
    peg = _success_last100(tmp_path / "peg" / "tdavq" / "seed0" / "metrics.csv")
    assert rows["Peg-in-hole: success over the last 100 trials (Fig. 12)"] == (
        f"{100 * peg:.0f} %",
        "yes" if peg > 0.95 else "no",
    )
    m = _success_last100(tmp_path / "fig6" / "merge" / "seed0" / "metrics.csv")
    n = _success_last100(tmp_path / "fig6" / "no-merge" / "seed0" / "metrics.csv")
    assert rows["Critical maze: merging and no merging learn equally well (Fig. 8)"] == (
        f"success over last 100: {m:.0%} vs {n:.0%}",
        "yes" if abs(m - n) <= 0.05 else "no",
    )
    # Fig. 5b rows for both variants and both rules
    for variant in ("tdavq", "early"):
        (r,) = [r for r in summaries["fig5"]["runs"] if r["variant"] == variant]
        for rule in ("frozen greedy", "learner's rule"):
            when = r["trials"]
            assert f"Open maze (Fig. 5b) after {when} trials, {rule}" in rows
    assert rep.read_text().count("![") >= 10


@settings(max_examples=60, deadline=None)
@example([(100, True, 1.25, 20, 150)] * 4 + [(90, False, 1.0, 20, 150)])  # each edge exactly
@given(
    st.lists(
        st.tuples(
            st.integers(20, 260),  # cells
            st.booleans(),  # solved
            st.one_of(st.just(math.nan), st.floats(1.0, 2.0)),  # greedy path / shortest
            st.integers(5, 40),  # cells on the greedy path
            st.integers(60, 300),  # peak cells
        ),
        min_size=1,
        max_size=7,
    )
)
def test_the_reports_per_seed_statistics_are_the_median_and_range(seeds):
    """The fig6 rows of REPORT.md from per-seed records, recomputed here with the statistics
    module: "median (min to max)" over seeds (a single value when all agree), the verdicts on
    the median, seeds solved counted, a seed without a greedy path left out."""
    runs = [
        {"variant": "merge", "seed": k, "cells": c, "solved": ok, "greedy_stretch": s,
         "cells_on_path": p, "max_cells": peak}
        for k, (c, ok, s, p, peak) in enumerate(seeds)
    ]  # fmt: skip
    got = {
        claim: (ours, verdict) for claim, _, ours, verdict in report.rows({"fig6": {"runs": runs}})
    }

    def stat(vals, fmt="{:.0f}"):
        if not vals:
            return "n/a"
        med = fmt.format(statistics.median(vals))
        lo, hi = min(vals), max(vals)
        return med if lo == hi else f"{med} ({fmt.format(lo)}–{fmt.format(hi)})"

    cells = [r["cells"] for r in runs]
    close = abs(statistics.median(cells) - 90) <= 0.25 * 90
    assert got["Critical maze with merging: cells after 5000 trials (Figs. 6, 7)"] == (
        stat(cells), "close" if close else "fewer cells")  # fmt: skip
    solved = sum(r["solved"] for r in runs)
    assert got["Critical maze with merging: seeds solved (≥ 90 % over last 100)"] == (
        f"{solved}/{len(runs)}", "yes" if solved >= 0.8 * len(runs) else "no")  # fmt: skip
    stretch = [r["greedy_stretch"] for r in runs if not math.isnan(r["greedy_stretch"])]
    assert got["Critical maze with merging: greedy path / shortest path"] == (
        stat(stretch, "{:.2f}"),
        "yes" if stretch and statistics.median(stretch) <= 1.25 else "no",
    )
    on_path = [r["cells_on_path"] for r in runs]
    assert got["Critical maze: cells visited on the greedy path"] == (
        stat(on_path), "more" if statistics.median(on_path) > 20 else "close")  # fmt: skip
    peak = [r["max_cells"] for r in runs]
    assert got["Critical maze: peak cells before merging brings them down (Fig. 7)"] == (
        stat(peak), "fewer" if statistics.median(peak) < 150 else "close")  # fmt: skip
