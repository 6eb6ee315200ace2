"""The paper's experiments and the report, end to end in quick mode."""

from tdavq_ros.experiments.paper import EXPERIMENTS, run_experiment
from tdavq_ros.experiments.report import load_summaries, write


def test_every_experiment_quick_smoke_writes_csv_figures_and_report(tmp_path):
    summaries = {}
    for name in EXPERIMENTS:
        s = run_experiment(name, 1, tmp_path / name, jobs=2, quick=True, progress=False)
        summaries[name] = s
        for r in s["runs"]:
            d = tmp_path / name / r["variant"] / "seed0"
            assert (d / "metrics.csv").stat().st_size > 0 and (d / "checkpoint.npz").exists()
        assert list((tmp_path / name).glob("*.png")), name
    rep = write(tmp_path, load_summaries(tmp_path, list(EXPERIMENTS)), 1.0, 1, True)
    text = rep.read_text()
    for claim in (
        "Open maze: cells",
        "Critical maze with merging",
        "Uniform grid",
        "Peg-in-hole: success",
        "Fixed grid on peg-in-hole",
    ):
        assert claim in text
    assert text.count("![") >= 10
