"""The paper's experiments, one definition each, run over seeds in parallel processes.

Each experiment is a set of variants (a task file plus changes to it); each (variant, seed) is
one headless run writing ``<out>/<variant>/seed<k>/{metrics.csv, checkpoint.npz, summary.json}``.
After the runs, the experiment's figures and its rows of the report are written.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.core import FAITHFUL, load
from tdavq_ros.experiments import fig5b
from tdavq_ros.experiments.backend import Run, execute
from tdavq_ros.experiments.runs import describe, finished_run, plot_partition, train_run
from tdavq_ros.training import run_config
from tdavq_ros.training.trial_log import read_metrics


@dataclass
class Variant:
    name: str
    task: str  # built-in task name or path
    learner: dict[str, Any] = field(default_factory=dict)
    run: dict[str, Any] = field(default_factory=dict)  # trials, max_steps, merge_every
    kind: str | None = None  # learner kind override (tdavq | grid)
    quick: dict[str, Any] = field(default_factory=dict)  # run changes in --quick mode
    note: str = ""

    def config(self, quick: bool) -> run_config.RunConfig:
        cfg = run_config.load(self.task)
        run = {**self.run, **(self.quick if quick else {})}
        learner = dict(self.learner)
        if quick and "epsilon_decay_trials" not in learner:
            trials = run.get("trials", cfg.trials)
            learner["epsilon_decay_trials"] = max(1, int(0.8 * trials))
        cfg = cfg.replace(**run).with_learner(**learner)
        return cfg.replace(learner_kind=self.kind) if self.kind else cfg


@dataclass
class Experiment:
    name: str
    title: str
    variants: list[Variant]
    after: Callable[..., dict[str, Any]] | None = None  # extra per-seed work (fig5's extension)


def _fig6(quick_trials: int = 300) -> list[Variant]:
    q = {"trials": quick_trials, "merge_every": 100}
    return [
        Variant("merge", "critical_maze", run={"merge_every": 500}, quick=q),
        Variant("no-merge", "critical_maze", run={"merge_every": 0}, quick={**q, "merge_every": 0}),
        Variant(
            "faithful",
            "critical_maze",
            learner=dict(FAITHFUL),
            run={"merge_every": 500},
            quick=q,
            note="every ambiguity read literally (README: Options)",
        ),
    ]


EXPERIMENTS: dict[str, Experiment] = {
    "fig5": Experiment(
        "fig5",
        "Open maze (Fig. 5)",
        [
            Variant("tdavq", "open_maze", run={"trials": 1000}, quick={"trials": 200}),
            Variant(
                "early",
                "open_maze",
                run={"trials": 200},
                quick={"trials": 60},
                note="Fig. 5b's protocol where a failed region exists: after 200 trials",
            ),
        ],
    ),
    "fig6": Experiment("fig6", "Critical-region maze (Figs. 6-8)", _fig6()),
    "grid-maze": Experiment(
        "grid-maze",
        "Uniform grid on the critical-region maze (Sec. 4.1)",
        [
            Variant(
                "grid",
                "critical_maze",
                kind="grid",
                run={"trials": 10000, "max_steps": 1000, "merge_every": 0},
                quick={"trials": 40},
            ),
        ],
    ),
    "peg": Experiment(
        "peg",
        "Peg-in-hole (Figs. 10-12)",
        [
            Variant(
                "tdavq",
                "peg_in_hole",
                run={"trials": 10000, "max_steps": 600},
                quick={"trials": 300},
            ),
        ],
    ),
    "grid-peg": Experiment(
        "grid-peg",
        "Fixed grid on the peg-in-hole task (Sec. 5)",
        [
            Variant(
                "grid",
                "peg_in_hole",
                kind="grid",
                run={"trials": 10000, "max_steps": 600},
                quick={"trials": 40},
            ),
        ],
    ),
}


def run_one(
    exp_name: str, vi: int, seed: int, out: str, quick: bool, resume: bool = False
) -> dict[str, Any]:
    """One (variant, seed) run on a worker; with ``resume`` a finished run of the same trial
    count is read back from its ``summary.json`` instead."""
    exp = EXPERIMENTS[exp_name]
    v = exp.variants[vi]
    cfg = v.config(quick)
    d = Path(out) / v.name / f"seed{seed}"
    if resume and (old := finished_run(d, trials=cfg.trials)):
        return old
    after = exp.after
    summary = train_run(
        cfg, seed, d, (lambda c, a, w, dd: after(c, a, w, dd, seed, quick)) if after else None
    )
    summary.update(variant=v.name, seed=seed, task=v.task, learner_kind=cfg.learner_kind)
    (d / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


EXPERIMENTS["fig5"].after = fig5b.extension


def run_experiment(
    name: str,
    seeds: int,
    out: str | os.PathLike[str],
    jobs: int | None = None,
    quick: bool = False,
    progress: bool = True,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
) -> dict[str, Any]:
    """Run every (variant, seed) of an experiment on a backend, then its figures; returns the
    summaries. A run that failed is listed under ``failed`` (the others are kept)."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r} (known: {', '.join(EXPERIMENTS)})")
    exp = EXPERIMENTS[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [
        Run(
            f"{exp.variants[vi].name} seed {s}",
            run_one,
            (name, vi, s, str(out), quick, resume),
            cost=_cost(exp.variants[vi], quick),
        )
        for vi in range(len(exp.variants))
        for s in range(seeds)
    ]
    t0 = time.perf_counter()
    done = execute(
        runs,
        backend,
        jobs,
        address,
        label=name,
        progress=progress,
        describe=describe,
    )
    results = sorted((r for r in done if "error" not in r), key=lambda r: (r["variant"], r["seed"]))
    summary = {
        "experiment": name,
        "title": exp.title,
        "seeds": seeds,
        "quick": quick,
        "wall_s": time.perf_counter() - t0,
        "runs": results,
        "failed": [r for r in done if "error" in r],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    figures(name, out, results, quick)
    return summary


def _cost(v: Variant, quick: bool) -> float:
    """Trials times the step limit, and a grid that never learns pays all of it."""
    cfg = v.config(quick)
    return cfg.trials * cfg.max_steps * (5.0 if cfg.learner_kind == "grid" else 1.0)


def figures(name: str, out: Path, results: list[dict[str, Any]], quick: bool) -> list[Path]:
    """The experiment's figures from what the runs wrote."""
    exp = EXPERIMENTS[name]
    by_var: dict[str, list[dict[str, np.ndarray]]] = {}
    for r in results:
        by_var.setdefault(r["variant"], []).append(
            read_metrics(out / r["variant"] / f"seed{r['seed']}" / "metrics.csv")
        )
    made = []

    def fig(fname: str, **kw: Any) -> None:
        p = out / fname
        plots.curves(path=p, **kw)
        made.append(p)

    steps = {v: [m["steps"] for m in ms] for v, ms in by_var.items()}
    succ = {v: [m["success"] for m in ms] for v, ms in by_var.items()}
    cells = {v: [m["cells"] for m in ms] for v, ms in by_var.items()}
    if name == "fig6":
        fig("fig7_cells.png", series=cells, title="Cells per trial (Fig. 7)", ylabel="cells")
        fig(
            "fig8_learning.png",
            series=steps,
            title="Learning curves (Fig. 8)",
            ylabel="steps per trial (50-trial mean)",
            window=50,
            logy=True,
        )
    elif name in ("peg", "grid-peg"):
        fig(
            "fig11_steps.png",
            series=steps,
            window=200,
            ylabel="steps (200-trial mean)",
            title="Steps to insertion, 200-trial moving average (Fig. 11)",
            hline=100,
            hline_label="100 steps",
        )
        fig(
            "fig12_success.png",
            series=succ,
            window=100,
            ylabel="success rate",
            title="Successful insertions over 100 trials (Fig. 12)",
            hline=0.95,
            hline_label="95 %",
        )
    else:
        fig(
            f"{name}_learning.png",
            series=steps,
            window=50,
            logy=True,
            title=f"{exp.title}: steps per trial",
            ylabel="steps per trial (50-trial mean)",
        )
        fig(
            f"{name}_success.png",
            series=succ,
            window=100,
            ylabel="success rate",
            title=f"{exp.title}: success over 100 trials",
        )
    # partitions of seed 0 of every TD-AVQ variant
    for r in results:
        if r["seed"] != 0 or r["learner_kind"] != "tdavq":
            continue
        v = next(v for v in exp.variants if v.name == r["variant"])
        cfg = v.config(quick)
        d = out / v.name / "seed0"
        agent = load(d / "checkpoint.npz")
        world = cfg.make_world()
        try:
            label = {"fig6": {"merge": "fig6a", "no-merge": "fig6b"}}.get(name, {}).get(
                v.name, {"fig5": "fig5a", "peg": "fig10"}.get(name, name)
            )
            p = out / f"{label}_partition_{v.name}.png"
            plot_partition(cfg, agent, world, p, f"{exp.title}, {v.name}")
            made.append(p)
        finally:
            world.close()
    if name == "fig5":  # Fig. 5b: the failed region before and after, for both variants
        for variant, tag in (("tdavq", "fig5b"), ("early", "fig5b_early")):
            for stage in ("before", "extended"):
                src = out / variant / "seed0" / f"partition_{stage}.png"
                if src.exists():
                    target = out / f"{tag}_partition_{stage}.png"
                    target.write_bytes(src.read_bytes())
                    made.append(target)
    return made
