"""``tdavq sweep``: a grid of settings x seeds on one task, a table (SWEEP.md) and a figure.

    tdavq sweep critical_maze --set rho=0.01,0.05,0.2 --set merge_every=100,500 --seeds 10

``--set name=v1,v2,...`` names a learner setting (``rho``, ``delta``, ``chi``, ``bump_rule``, ...;
numbers or a named choice), a run setting (``merge_every``, ``max_steps``), a task reward
(``step_reward``, ``bump_penalty``, ``goal_reward``), the learner ``kind`` (``tdavq``, ``grid``,
``tiles``: the task file's ``grid`` section sets the grid and the tile coder's box) or the tile
size ``tile_cells`` (tiles this many grid cells wide in every dimension); every combination
runs ``--seeds`` seeds of ``--trials`` trials (default: the task file's) on a backend. Each run
writes ``<out>/<setting>/seed<k>/{metrics.csv, checkpoint.npz, summary.json}``; ``--resume``
keeps finished runs. The table has, per setting: seeds solved, last-100 success, final steps,
cells, peak cells (medians and ranges over seeds); the figure puts each setting at its median
cells against its median success, with the seeds' ranges as bars.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.core import LearnerConfig, schema
from tdavq_ros.experiments.backend import Run, execute
from tdavq_ros.experiments.runs import describe, finished_run, train_run
from tdavq_ros.training import run_config
from tdavq_ros.training.tasks import TaskParams


@dataclasses.dataclass(frozen=True)
class TileSize:
    """The sweep's tile size: a multiple of the grid cell (``tiles.tile`` is a vector)."""

    tile_cells: float = schema.setting(
        0.0, "tile coding: tiles this many grid cells wide in every dimension (0: the task "
        "file's tiles.tile)", ge=0.0,
    )  # fmt: skip


#: What ``--set`` may name: a learner setting, a run setting (the budget is ``--trials``), a
#: task reward, the learner kind or the tile size, each with its declaration (type, range,
#: choices) from the schema.
SWEEPABLE: dict[str, tuple[str, Any, Any]] = {
    **{n: ("kind", f, sp) for n, (f, sp) in schema.params(run_config.LearnerKind).items()},
    **{n: ("tiles", f, sp) for n, (f, sp) in schema.params(TileSize).items()},
    **{n: ("learner", f, sp) for n, (f, sp) in schema.params(LearnerConfig).items()},
    **{n: ("run", f, sp) for n, (f, sp) in schema.params(run_config.RunParams).items()
       if n != "trials"},
    **{n: ("task", f, sp) for n, (f, sp) in schema.params(TaskParams).items()
       if n in ("step_reward", "bump_penalty", "goal_reward")},
}  # fmt: skip


def parse_sets(items: list[str]) -> dict[str, list[Any]]:
    """``["rho=0.01,0.2", "bump_rule=redraw,self_td"]`` -> {name: values}; names the bad part."""
    axes: dict[str, list[Any]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not text or name not in SWEEPABLE:
            known = ", ".join(sorted(SWEEPABLE))
            raise ValueError(f"bad --set {item!r}: expected name=v1,v2 with a name in {known}")
        k = schema.kind(SWEEPABLE[name][1])
        vals = []
        for v in text.split(","):
            if k in ("int", "float"):
                try:
                    v = int(v) if k == "int" else float(v)
                except ValueError:
                    raise ValueError(f"--set {name}: {v!r} is not a number") from None
            vals.append(checked(name, v))
        axes[name] = vals
    return axes


def checked(name: str, v: Any) -> Any:
    """One value of a swept setting, checked against its declaration (type, range, choices)."""
    if name not in SWEEPABLE:
        raise ValueError(f"cannot sweep {name!r}: the settings are {', '.join(sorted(SWEEPABLE))}")
    _, f, spec = SWEEPABLE[name]
    try:
        return schema.coerce(name, schema.kind(f), spec, v)
    except ValueError as e:
        raise ValueError(f"--set {name}: {e}") from None


def label(setting: dict[str, Any]) -> str:
    return ",".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in setting.items()
    )


def sweep_config(task: str, setting: dict[str, Any], trials: int | None) -> run_config.RunConfig:
    cfg = run_config.load(task)
    group = {k: SWEEPABLE[k][0] for k in setting}
    run = {k: v for k, v in setting.items() if group[k] == "run"}
    task_changes = {k: v for k, v in setting.items() if group[k] == "task"}
    learner = {k: v for k, v in setting.items() if group[k] == "learner"}
    cfg = cfg.replace(**run, task=dataclasses.replace(cfg.task, **task_changes))
    cfg = cfg.with_learner(**learner)
    if "kind" in setting:
        cfg = cfg.replace(learner_kind=setting["kind"])
    if setting.get("tile_cells"):
        if cfg.learner_kind != "tiles":
            raise ValueError(f"tile_cells applies to kind=tiles, not {cfg.learner_kind}")
        k = setting["tile_cells"]
        cfg = cfg.replace(tiles={**cfg.tiles, "tile": tuple(k * c for c in cfg.grid["cell"])})
    if run_config.lacks_grid(cfg.learner_kind, cfg.grid):
        raise ValueError(f"kind={cfg.learner_kind} needs the task file's grid: low, high, cell")
    if trials:
        cfg = cfg.replace(trials=trials).with_learner(
            epsilon_decay_trials=max(
                1, round(cfg.learner.epsilon_decay_trials * trials / cfg.trials)
            )
        )
    return cfg


def run_setting(
    task: str, setting: dict[str, Any], seed: int, trials: int | None, out: str, resume: bool
) -> dict[str, Any]:
    """One (setting, seed) run on a worker; its summary.json beside its log and checkpoint."""
    cfg = sweep_config(task, setting, trials)
    d = Path(out) / (label(setting) or "defaults") / f"seed{seed}"
    if resume and (old := finished_run(d, trials=cfg.trials, setting=setting)):
        return old
    s = train_run(cfg, seed, d)
    s.update(setting=setting, label=label(setting), seed=seed)
    (d / "summary.json").write_text(json.dumps(s, indent=1))
    return s


def run_sweep(
    task: str,
    axes: dict[str, list[Any]],
    seeds: int,
    out: str | os.PathLike[str],
    trials: int | None = None,
    jobs: int | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    quick: bool = False,
) -> Path:
    """Every setting x seed on a backend; SWEEP.md and sweep.png under ``out``."""
    run_config.resolve(task)  # a bad task name stops here, with the known ones
    if quick:
        trials = trials or 30
    axes = {name: [checked(name, v) for v in vals] for name, vals in axes.items()}
    settings = [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())] or [{}]
    for st in settings:
        sweep_config(task, st, trials)  # a bad combination stops before any run starts
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [
        Run(
            f"{label(st) or 'defaults'} seed {s}",
            run_setting,
            (task, st, s, trials, str(out), resume),
        )
        for st in settings
        for s in range(seeds)
    ]
    t0 = time.perf_counter()
    done = execute(
        runs,
        backend,
        jobs,
        address,
        label="sweep",
        describe=describe,
    )
    wall = time.perf_counter() - t0
    ok = [r for r in done if "error" not in r]
    (out / "sweep.json").write_text(json.dumps(done, indent=1))
    return write_sweep(out, task, settings, ok, [r for r in done if "error" in r], seeds, wall)


def median_range(vals: list[float], fmt: str) -> str:
    v = [x for x in vals if x == x and x is not None]
    if not v:
        return "–"
    med, lo, hi = float(np.median(v)), min(v), max(v)
    return fmt.format(med) if lo == hi else f"{fmt.format(med)} ({fmt.format(lo)}–{fmt.format(hi)})"


def write_sweep(
    out: Path,
    task: str,
    settings: list[dict[str, Any]],
    results: list[dict[str, Any]],
    failed: list[dict[str, Any]],
    seeds: int,
    wall: float,
) -> Path:
    maze = any("greedy_stretch" in r for r in results)
    lines = [
        f"# Sweep on {task}",
        "",
        f"{seeds} seeds per setting, {results[0]['trials'] if results else '?'} trials each; wall "
        f"time {wall / 60:.1f} min. Solved: success >= 90 % over a seed's last 100 trials. "
        "Medians over seeds (min–max).",
        "",
        "| setting | solved | last-100 success | final steps | cells | peak cells |"
        + (" greedy path / shortest | cells on the greedy path |" if maze else ""),
        "|---|---|---|---|---|---|" + ("---|---|" if maze else ""),
    ]
    points = {}
    for st in settings:
        rs = [r for r in results if r["setting"] == st]
        if not rs:
            continue
        name = label(st) or "task file defaults"
        row = (
            f"| {name} | {sum(r['solved'] for r in rs)}/{len(rs)} | "
            f"{median_range([r['success_last100'] for r in rs], '{:.2f}')} | "
            f"{median_range([r['final_steps'] for r in rs], '{:.0f}')} | "
            f"{median_range([r['cells'] for r in rs], '{:.0f}')} | "
            f"{median_range([r['max_cells'] for r in rs], '{:.0f}')} |"
        )
        if maze:
            row += (
                f" {median_range([r.get('greedy_stretch', float('nan')) for r in rs], '{:.2f}')} | "
                f"{median_range([r.get('cells_on_path', float('nan')) for r in rs], '{:.0f}')} |"
            )
        lines.append(row)
        points[name] = ([r["cells"] for r in rs], [r["success_last100"] for r in rs])
    if failed:
        lines += ["", "Runs that failed (their error):", ""]
        lines += [f"- {r['run']}: {r['error']}" for r in failed]
    fig = out / "sweep.png"
    plots.spread(points, fig, f"{task}: cells against success, one point per setting",
                 "cells at the end", "success over the last 100 trials")  # fmt: skip
    lines += ["", f"![sweep]({fig.name})", ""]
    path = out / "SWEEP.md"
    path.write_text("\n".join(lines) + "\n")
    return path
