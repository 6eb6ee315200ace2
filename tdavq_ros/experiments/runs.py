"""One run of an experiment, a sweep or the peers: train it, summarize it, read it back.

Shared by every multi-run command: a run trains into its own folder (``metrics.csv``,
``checkpoint.npz``), its summary is a small dict of per-seed numbers (written as
``summary.json`` by the caller), and ``--resume`` reads a finished one back.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import greedy_rollout, learner_rollout, train

SOLVED = 0.9  # success rate over a seed's last 100 trials that counts as solved


def summarize(cfg: run_config.RunConfig, res: list, agent: Any, wall: float) -> dict[str, Any]:
    """Per-seed numbers from the per-trial results."""
    ok = np.array([r.success for r in res], dtype=float)
    steps = np.array([r.steps for r in res], dtype=float)
    cells = np.array([r.cells for r in res])
    last = ok[-100:]
    win = np.convolve(ok, np.ones(100), "valid") / 100 if len(ok) >= 100 else np.zeros(0)
    first90 = int(np.argmax(win >= SOLVED)) + 100 if (win >= SOLVED).any() else -1
    succ_last = steps[-100:][last > 0]
    return {
        "trials": len(res),
        "success_last100": float(last.mean()) if len(last) else 0.0,
        "solved": bool(len(last) and last.mean() >= SOLVED),
        "first_success": int(np.argmax(ok)) + 1 if ok.any() else -1,
        "trial_90pct": first90,
        "successes": int(ok.sum()),
        "final_steps": float(np.median(succ_last)) if len(succ_last) else float("nan"),
        "cells": int(agent.n_cells),
        "max_cells": int(cells.max()) if len(cells) else 0,
        "total_steps": int(steps.sum()),
        "wall_s": wall,
    }


def maze_extras(cfg, agent, world) -> dict[str, Any]:
    """Greedy policy from every start of the task's start region, and path lengths."""
    task = cfg.make_task()
    reached, lengths, visited = [], [], []
    for st in world.starts:
        ok, n, path = greedy_rollout(
            world, task, agent, max_steps=4 * len(world.starts) + 200, options={"start": st}
        )
        reached.append(ok)
        if ok:
            lengths.append(n / max(world.shortest_path(st), 1))
            visited.append(len({agent.cell_of(p) for p in path}))
    return {
        "learner_reach": learner_reach(cfg, agent, world),
        "greedy_reach": float(np.mean(reached)),
        "greedy_stretch": float(np.median(lengths)) if lengths else float("nan"),
        "cells_on_path": float(np.median(visited)) if visited else float("nan"),
        "lattice_states": len(world._lattice_in((0.0, 0.0, world.width, world.height))),
    }


def learner_reach(cfg, agent, world) -> float:
    """Share of the task's starts from which the agent, acting as the learner does at
    epsilon 0 (``learner_rollout``), reaches the goal."""
    task, n = cfg.make_task(), 4 * len(world.starts) + 200
    return float(
        np.mean([learner_rollout(world, task, agent, n, options={"start": st})[0]
                 for st in world.starts])
    )  # fmt: skip


def finished_run(d: Path, **same: Any) -> dict[str, Any] | None:
    """The summary.json of a run already finished in ``d`` with the same values of ``same``
    (its trial count, its setting), marked ``resumed``; None when there is none."""
    f = d / "summary.json"
    if not f.exists():
        return None
    old = json.loads(f.read_text())
    if any(old.get(k) != v for k, v in same.items()):
        return None
    return {**old, "resumed": True}


def train_run(
    cfg: run_config.RunConfig, seed: int, d: Path, after: Callable[..., dict] | None = None
) -> dict[str, Any]:
    """Train one run into ``d`` (a checkpoint every tenth of it) and summarize it: the per-trial
    numbers, the greedy policy on a maze, and ``after(cfg, agent, world, d)``'s extras."""
    t0 = time.perf_counter()
    world = cfg.make_world()
    try:
        agent, res = train(cfg, seed=seed, out=d, world=world, save_every=max(cfg.trials // 10, 1))
        summary = summarize(cfg, res, agent, 0.0)
        summary.update(maze_extras(cfg, agent, world) if cfg.task.kind == "maze" else {})
        if after:
            summary.update(after(cfg, agent, world, d))
    finally:
        world.close()
    summary["wall_s"] = time.perf_counter() - t0
    return summary


def describe(r: dict[str, Any]) -> str:
    """A finished run in a progress line."""
    return f"success {r['success_last100']:.0%}, {r['cells']} cells"


def plot_partition(
    cfg, agent, world, path: Path, title: str, n_paths: int = 3, marks: list | tuple = ()
) -> None:
    task = cfg.make_task()
    paths = []
    rng = np.random.default_rng(0)
    starts = getattr(world, "starts", None)
    for k in range(n_paths):
        opts = {"start": starts[int(rng.integers(len(starts)))]} if starts else None
        if not starts:
            world.reset(seed=100 + k)
        ok, _, p = greedy_rollout(world, task, agent, cfg.max_steps, options=opts)
        paths.append(p)
    plots.partition(agent, world, path, title, task.directions, cfg.task.unit, paths, marks=marks)


def train_command(
    config: str, trials: int | None, seed: int, out: str | None, resume: str | None,
    save_every: int,
) -> str:  # fmt: skip
    """``tdavq train``: one headless run with progress, its trial log, checkpoint and figures;
    the line that says how it went."""
    from tdavq_ros.core import load
    from tdavq_ros.training.trial_log import read_metrics

    cfg = run_config.load(config)
    name = cfg.path.stem if cfg.path else "run"
    default_out = Path(resume).parent if resume else f"runs/{name}-s{seed}"
    dest = Path(out or default_out)
    total = trials if trials is not None else cfg.trials
    trials, agent = total, None
    if resume:
        agent = load(resume, expect=cfg.learner)
        trials = max(total - agent.trial, 0)
        print(f"resuming {resume} at trial {agent.trial}: {trials} more to reach {total}")
    t0 = time.perf_counter()
    world = cfg.make_world()
    try:
        agent, res = train(
            cfg,
            seed=seed,
            out=dest,
            trials=trials,
            agent=agent,
            world=world,
            progress=True,
            save_every=save_every,
            label=name,
            resume=resume,
            background_save=True,
        )
        s = summarize(cfg, res, agent, time.perf_counter() - t0)
        m = read_metrics(dest / "metrics.csv")
        plots.curves(
            {name: [m["steps"]]},
            dest / "learning.png",
            f"{name}: steps per trial",
            "steps (50-trial mean)",
            window=50,
            logy=True,
        )
        plots.curves(
            {name: [m["success"]]},
            dest / "success.png",
            f"{name}: success rate",
            "success over 100 trials",
            window=100,
        )
        plots.curves({name: [m["cells"]]}, dest / "cells.png", f"{name}: cells", "cells")
        if hasattr(agent, "codewords"):  # tile coding has no cells to draw
            plot_partition(cfg, agent, world, dest / "partition.png", name)
    finally:
        world.close()
    return (
        f"{name}: {s['trials']} trials in {s['wall_s']:.0f}s, success over the last 100 "
        f"{s['success_last100']:.0%}, {agent.n_cells} cells; files in {dest}/"
    )
