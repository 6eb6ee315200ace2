"""The merging study's verdicts, from rows made by hand (the sweeps themselves are tested in
test_backend and test_experiments)."""

import json

from tdavq_ros.experiments.merging import frontier_verdict, readings_verdict, write_merging


def _runs(setting, cells, solved, stretch=1.05, n=10, worst=0.95):
    label = ",".join(f"{k}={v}" for k, v in setting.items())
    return [
        {"setting": setting, "label": label, "cells": cells, "solved": i < solved,
         "greedy_stretch": stretch, "success_last100": 0.95 if i else worst,
         "max_cells": cells + 5,
         "cells_on_path": 20, "final_steps": 70, "trials": 5000, "seed": i,
         "learner_reach": 1.0, "greedy_reach": 0.5}
        for i in range(n)
    ]  # fmt: skip


def test_frontier_picks_the_fewest_cells_that_still_learn():
    ref = _runs({"merge_every": 0}, 84, 9)
    groups = {
        "rho=0.01,merge_every=500": _runs({"rho": 0.01, "merge_every": 500}, 84, 9),
        "rho=0.2,merge_every=500": _runs({"rho": 0.2, "merge_every": 500}, 68, 8),
        "rho=0.5,merge_every=500": _runs({"rho": 0.5, "merge_every": 500}, 40, 3),
        "rho=0.1,merge_every=500": _runs({"rho": 0.1, "merge_every": 500}, 60, 9, stretch=1.4),
        "rho=0.3,merge_every=500": _runs({"rho": 0.3, "merge_every": 500}, 50, 9, worst=0.3),
    }
    (text,) = frontier_verdict(ref, groups)
    # rho 0.5 solves too few, rho 0.1 has too long a path, rho 0.3 has a seed far below the
    # worst one without merging (0.3 < 0.95 - 0.1): rho 0.2 (8 >= 9 - 1) with 68 cells
    assert "is rho=0.2,merge_every=500: 68 cells against 84 without merging (19 % fewer)" in text
    assert (
        "learn worse: rho=0.5,merge_every=500; rho=0.1,merge_every=500; rho=0.3,merge_every=500"
        in text
    )
    (none,) = frontier_verdict(ref, {"rho=0.5,merge_every=100": groups["rho=0.5,merge_every=500"]})
    assert none.startswith("Merging every 500 trials: no ρ learns as well")


def test_readings_verdict_names_the_papers_shape():
    ref = _runs({"merge_every": 0}, 84, 9)
    studies = {
        "cost": {
            "a": _runs({"step_reward": -0.1, "merge_every": 0}, 210, 9),
            "b": _runs({"step_reward": -0.1, "merge_every": 500}, 95, 10),
            "c": _runs({"step_reward": -0.05, "merge_every": 0}, 160, 9),
            "d": _runs({"step_reward": -0.05, "merge_every": 500}, 90, 4),
            "e": _runs({"chi_signal": "td_error", "merge_every": 0}, 86, 9),
            "f": _runs({"chi_signal": "td_error", "merge_every": 500}, 86, 9),
        }
    }
    text = readings_verdict(ref, studies)
    assert (
        "step_reward=-0.1: 210 cells without merging, 95 with; solved 9/10 and 10/10 — "
        "the paper's shape." in text
    )
    assert any(
        t.startswith("step_reward=-0.05") and "but not its equal learning" in t for t in text
    )
    assert any(t.startswith("chi_signal=td_error") and "not the paper's shape" in t for t in text)


def test_merging_report_from_sweep_files(tmp_path):
    for study, rows in (
        ("reference", _runs({"merge_every": 0}, 84, 9)),
        ("frontier", _runs({"rho": 0.2, "merge_every": 100}, 70, 9)),
        ("readings-cost", _runs({"step_reward": -0.1, "merge_every": 0}, 200, 9)),
    ):
        (tmp_path / study).mkdir()
        (tmp_path / study / "sweep.json").write_text(json.dumps(rows))
    text = write_merging(tmp_path).read_text()
    assert (
        "| no merging (reference) | 10 | 9/10 | 0.95 | 84 | 89 | 100% | 50% | 1.05 | 20 | 70 |"
        in text
    )
    assert "| rho=0.2,merge_every=100 | 10 | 9/10 |" in text and "5000 trials" in text
    assert (tmp_path / "frontier.png").stat().st_size > 1000
    assert (tmp_path / "readings.png").stat().st_size > 1000


def test_tdavq_report_rewrites_the_report_with_the_merging_study(tmp_path):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    docs = Path(__file__).parent.parent / "docs" / "reproduction"
    for name in ("fig6", "peg"):
        (tmp_path / name).mkdir()
        shutil.copy(docs / name / "summary.json", tmp_path / name / "summary.json")
    m = tmp_path / "merging"
    for study, rows in (("reference", _runs({"merge_every": 0}, 84, 9)),
                        ("frontier", _runs({"rho": 0.2, "merge_every": 100}, 70, 9))):  # fmt: skip
        (m / study).mkdir(parents=True)
        (m / study / "sweep.json").write_text(json.dumps(rows))
    write_merging(m)
    tdavq = Path(sys.executable).parent / "tdavq"
    r = subprocess.run([str(tdavq), "report", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "REPORT.md").read_text()
    assert "Critical maze with merging: cells after 5000 trials" in text  # from fig6's summary
    assert "### Merge frontier" in text and "](merging/frontier.png)" in text
    assert "| rho=0.2,merge_every=100 | 10 | 9/10 |" in text
    r = subprocess.run([str(tdavq), "report", str(tmp_path / "nothing")], capture_output=True,
                       text=True)  # fmt: skip
    assert r.returncode == 2 and "no <experiment>/summary.json" in r.stderr
    assert "Traceback" not in r.stderr
