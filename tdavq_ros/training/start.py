"""Open an online run: a fresh learner, a checkpoint to start from, or a killed run resumed.

How the online session starts: the checkpoint lives at ``save_path`` and its trial log beside
it (``run.npz`` -> ``run.trials.csv``). With ``resume`` and a checkpoint there, the learner
(counters, RNG, epsilon position, codebook, Q, traces) and the log (cut back to the
checkpoint's trial) carry on; trial numbers continue.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from tdavq_ros.core import load

from .autosave import Autosaver
from .run_config import RunConfig
from .settings import PlannerSettings, trial_budget
from .tasks import Task
from .trainer import Trainer
from .trial_log import TrialLog

#: trial results an online run keeps in memory (it reads the last 100; the log has them all)
ONLINE_RESULTS = 1000


def npz_path(path: str | Path) -> Path:
    p = Path(path)
    return p if p.suffix == ".npz" else p.with_name(p.name + ".npz")


def log_path_for(save_path: str | Path) -> Path:
    """The trial log beside a checkpoint: ``run.npz`` -> ``run.trials.csv``."""
    p = npz_path(save_path)
    return p.with_name(p.stem + ".trials.csv")


def run_budget(max_trials: int, run_trials: int, start: int) -> int | None:
    """The trainer's (absolute) budget: ``max_trials`` trials (0: the task file's
    ``run.trials``, -1: no limit) after ``start``, the trial this run began at."""
    n = trial_budget(max_trials, run_trials)
    return None if n is None else start + n


def explore(agent: Any, s: PlannerSettings) -> None:
    """This run's exploration: ``evaluate`` (greedy, frozen), or a constant ``epsilon``, or the
    learner's own schedule."""
    if hasattr(agent, "frozen"):
        agent.frozen = s.evaluate
    eps = 0.0 if s.evaluate else s.epsilon
    if eps >= 0.0:
        agent.config = agent.config.replace(epsilon_schedule="constant", epsilon_start=eps)
        agent.epsilon = eps


def differing(checkpoint: Any, task: Any) -> list[str]:
    """The learner settings in which a checkpoint's configuration differs from the task
    file's, as ``name checkpoint (task file task)``."""
    a, b = checkpoint.to_dict(), task.to_dict()
    return [f"{k} {a[k]} (task file {b.get(k)})" for k in sorted(a) if a[k] != b.get(k)]


def open_trainer(
    cfg: RunConfig,
    task: Task,
    s: PlannerSettings,
    *,
    background: bool = True,
    on_error: Callable[[str], None] | None = None,
    info: Callable[[str], None] = lambda msg: None,
) -> Trainer:
    """A Trainer whose learner comes from ``save_path`` (``resume`` and the file exists), from
    ``checkpoint`` (a new trial log), or fresh with ``seed``; its budget is ``max_trials``."""
    save_path = npz_path(s.save_path)
    checkpoint, seed = s.checkpoint, s.seed
    keep = 0
    if s.resume and save_path.is_file():
        agent = load(save_path, expect=cfg.learner)
        keep = agent.trial
        info(f"resuming {save_path}: trial {agent.trial}, {agent.n_cells} cells")
    elif checkpoint:
        agent = load(checkpoint, expect=cfg.learner)
        diff = differing(agent.config, cfg.learner)
        info(
            f"starting from {checkpoint}: trial {agent.trial}, {agent.n_cells} cells; the "
            "checkpoint's learner settings apply, not the task file's"
            + (f": {', '.join(diff)}" if diff else " (the same)")
        )
    else:
        if save_path.is_file():
            info(f"resume is off: this new run overwrites {save_path} and its trial log")
        agent = cfg.make_agent(seed)
    try:
        log = TrialLog(log_path_for(save_path), keep=keep)
    except OSError as e:  # before any robot time is spent: refuse to start, naming the path
        raise ValueError(f"save_path {save_path}: cannot write the trial log beside it: {e}") from e
    saver = Autosaver(
        save_path,
        background=background,
        on_error=on_error,
        before_write=log.sync,
        saved_trial=agent.trial if keep else -1,
    )
    start = agent.trial - log.rows  # where this run began: 0, or a checkpoint's trial
    explore(agent, s)
    tr = Trainer(
        agent,
        task,
        cfg.max_steps,
        0 if s.evaluate else cfg.merge_every,
        budget=run_budget(s.max_trials, cfg.trials, start),
        log=log,
        saver=saver,
        save_every=s.save_every,
        keep_results=ONLINE_RESULTS,
    )
    tr.start_trial = start
    return tr
