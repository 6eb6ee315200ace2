"""Headless training: world + task + learner in one process at full speed.

The loop reads like Fig. 3's outer loop (and is the ROS planner's loop minus the transport)::

    obs = world.reset();  u = agent.start_trial(task.reset(obs))
    repeat: obs = world.step(u); x, g, done, bumped = task.step(obs); u = agent.step(g, x, ...)
    agent.end_trial();  every merge_every trials: agent.merge()
"""

from __future__ import annotations

import csv
import math
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from tdavq_ros.core import TDLearner, save
from tdavq_ros.training.run_config import RunConfig
from tdavq_ros.training.tasks import Task

FIELDS = ("trial", "steps", "return", "success", "cells", "epsilon", "merged")


@dataclass
class TrialResult:
    trial: int
    steps: int
    ret: float
    success: bool
    cells: int
    epsilon: float
    merged: int = 0  # cells removed by a merge right after this trial

    def row(self) -> dict[str, Any]:
        d = asdict(self)
        d["return"] = round(d.pop("ret"), 6)
        d["success"] = int(d["success"])
        d["epsilon"] = round(d["epsilon"], 6)
        return d


def run_trial(
    world: Any,
    task: Task,
    agent: TDLearner,
    max_steps: int,
    options: dict[str, Any] | None = None,
    seed: int | None = None,
    path: list[tuple[float, float]] | None = None,
) -> tuple[int, float, bool]:
    """One learning trial; returns (steps, return, success)."""
    obs, _ = world.reset(seed=seed, options=options)
    x = task.reset(obs)
    u = agent.start_trial(x)
    step, tstep, astep = world.step, task.step, agent.step
    ret = 0.0
    success = False
    n = 0
    while n < max_steps:
        obs = step(u)[0]
        n += 1
        x, g, done, bumped = tstep(obs)
        ret += g
        if path is not None:
            path.append((float(obs["pose"][0]), float(obs["pose"][1])))
        u = astep(g, x, done, bumped)
        if done:
            success = True
            break
    agent.end_trial()
    return n, ret, success


def greedy_rollout(
    world: Any, task: Task, agent: TDLearner, max_steps: int, options: dict[str, Any] | None = None
) -> tuple[bool, int, list]:
    """Follow the greedy policy without learning; returns (reached, steps, path in metres)."""
    obs, _ = world.reset(options=options)
    task.reset(obs)
    path = [(float(obs["pose"][0]), float(obs["pose"][1]))]
    for n in range(1, max_steps + 1):
        u = agent.greedy_action(task.state(obs))
        obs = world.step(u)[0]
        _, _, done, _ = task.step(obs)
        path.append((float(obs["pose"][0]), float(obs["pose"][1])))
        if done:
            return True, n, path
    return False, max_steps, path


class Progress:
    """A one-line progress display on stderr (redrawn on a terminal, a line a while else)."""

    def __init__(
        self, total: int, label: str = "", stream: TextIO | None = None, every_s: float = 0.5
    ) -> None:
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every = every_s if self.tty else max(every_s, 10.0)
        self.t0 = self.last = time.monotonic()

    def update(self, done: int, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.every:
            return
        self.last = now
        frac = done / self.total if self.total else 1.0
        width = 24
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta = (now - self.t0) / frac * (1 - frac) if frac > 0 else float("nan")
        line = f"{self.label} [{bar}] {done}/{self.total} {text} eta {_fmt_s(eta)}"
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(100))
            if force and done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    return f"{int(s // 60)}m{int(s % 60):02d}s" if s >= 60 else f"{s:.0f}s"


def train(
    cfg: RunConfig,
    seed: int = 0,
    out: str | os.PathLike[str] | None = None,
    trials: int | None = None,
    agent: TDLearner | None = None,
    world: Any = None,
    progress: bool = False,
    start_options: Callable[[int], dict | None] | None = None,
    checkpoint_every: int = 0,
    label: str = "",
) -> tuple[TDLearner, list[TrialResult]]:
    """Train for ``trials`` trials (default: the config's), optionally continuing ``agent``.

    With ``out``: per-trial metrics are appended to ``metrics.csv`` as they come (flushed, so a
    crash loses at most the trial in progress), a checkpoint is written every
    ``checkpoint_every`` trials and at the end (``checkpoint.npz``).
    """
    trials = cfg.trials if trials is None else trials
    agent = agent if agent is not None else cfg.make_agent(seed)
    own_world = world is None
    world = world if world is not None else cfg.make_world()
    task = cfg.make_task()
    results: list[TrialResult] = []
    writer = f = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        mpath = out / "metrics.csv"
        fresh = not mpath.exists() or agent.trial == 0
        f = open(mpath, "w" if fresh else "a", newline="")
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        if fresh:
            writer.writeheader()
    bar = Progress(trials, label or f"seed {seed}") if progress else None
    recent: deque[bool] = deque(maxlen=100)
    first = agent.trial
    try:
        for i in range(trials):
            opts = start_options(i) if start_options else None
            steps, ret, ok = run_trial(
                world,
                task,
                agent,
                cfg.max_steps,
                options=opts,
                seed=seed if (i == 0 and first == 0) else None,
            )
            merged = 0
            if cfg.merge_every and agent.trial % cfg.merge_every == 0 and hasattr(agent, "merge"):
                before, after = agent.merge()
                merged = before - after
            r = TrialResult(
                agent.trial,
                steps,
                ret,
                ok,
                agent.n_cells,
                agent.config.epsilon(agent.trial - 1),
                merged,
            )
            results.append(r)
            recent.append(ok)
            if writer is not None:
                writer.writerow(r.row())
                f.flush()
            if (
                out is not None
                and checkpoint_every
                and agent.trial % checkpoint_every == 0
                and isinstance(agent, TDLearner)
            ):
                save(agent, Path(out) / "checkpoint.npz")
            if bar:
                bar.update(
                    i + 1,
                    f"success {sum(recent) / len(recent):4.0%} cells "
                    f"{agent.n_cells:4d} eps {r.epsilon:.2f}",
                    force=i + 1 == trials,
                )
    finally:
        if f is not None:
            f.close()
        if out is not None and isinstance(agent, TDLearner):  # tile coding has no checkpoint
            save(agent, Path(out) / "checkpoint.npz")
        if own_world:
            world.close()
    return agent, results


def read_metrics(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """metrics.csv -> columns as arrays."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return (
        {k: np.array([float(r[k]) for r in rows]) for k in FIELDS}
        if rows
        else {k: np.zeros(0) for k in FIELDS}
    )


def moving_average(x: Iterable[float], n: int) -> np.ndarray:
    x = np.asarray(list(x), dtype=float)
    if len(x) == 0:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    out = np.empty(len(x))
    for i in range(len(x)):
        lo = max(0, i + 1 - n)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out
