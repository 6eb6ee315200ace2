"""Headless training: world + task + learner in one process at full speed, through the Trainer.

The loop is the planner's control loop minus the transport: the world's observation goes to the
same ``Trainer`` the ROS planner drives, and the action it returns goes back to the world::

    obs = world.reset()
    while trainer has trials to run:
        u = trainer.observe(obs)                    # start, step or end a trial
        obs = world.step(u) if trainer.phase is RUNNING else world.reset(); trainer.world_reset()
"""

from __future__ import annotations

import copy
import os
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tdavq_ros import fast
from tdavq_ros.core import TDLearner, load, read_extra

from .autosave import Autosaver
from .progress import bar as progress_bar
from .run_config import RunConfig
from .settings import PlannerSettings
from .tasks import Task
from .trainer import Phase, Trainer
from .trial_log import TrialLog, TrialResult

CHECKPOINT = "checkpoint.npz"
METRICS = "metrics.csv"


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


def learner_rollout(
    world: Any, task: Task, agent: TDLearner, max_steps: int, options: dict[str, Any] | None = None
) -> tuple[bool, int, list]:
    """The learner as it acts, at epsilon = 0, on a copy (the agent is left as it was).

    Unlike ``greedy_rollout`` (argmax of the current cell on every step, ties to the lowest
    action, a bump changes nothing) this is the learner's own decision rule: a decision at each
    cell change, ties at random, and a bump handled by its bump rule (``self_td``: a TD update
    on the bumped action, then a greedy redraw), so learning within the trial is part of it.
    Returns (reached, steps, path in metres).
    """
    a = copy.deepcopy(agent)
    a.config = a.config.replace(epsilon_start=0.0, epsilon_end=0.0, epsilon_schedule="constant")
    a.end_trial()
    obs, _ = world.reset(options=options)
    u = a.start_trial(task.reset(obs))
    path = [(float(obs["pose"][0]), float(obs["pose"][1]))]
    for n in range(1, max_steps + 1):
        obs = world.step(u)[0]
        x, g, done, bumped = task.step(obs)
        path.append((float(obs["pose"][0]), float(obs["pose"][1])))
        u = a.step(g, x, terminal=done, bumped=bumped)
        if done:
            return True, n, path
    return False, max_steps, path


def world_rng(world: Any) -> dict[str, Any] | None:
    """The world's random stream state (Gymnasium's ``np_random``), for a checkpoint."""
    rng = getattr(world, "np_random", None)
    return rng.bit_generator.state if rng is not None else None


def train(
    cfg: RunConfig,
    seed: int = PlannerSettings.seed,
    out: str | os.PathLike[str] | None = None,
    trials: int | None = None,
    agent: TDLearner | None = None,
    world: Any = None,
    progress: bool = False,
    start_options: Callable[[int], dict | None] | None = None,
    save_every: int = PlannerSettings.save_every,
    label: str = "",
    resume: str | os.PathLike[str] | None = None,
    background_save: bool = False,
    use_fast: bool = True,
    on_fast: Callable[[Any], None] | None = None,
) -> tuple[TDLearner, list[TrialResult]]:
    """Train for ``trials`` trials (default: the config's), optionally continuing ``agent``.

    With ``out``: the trial log ``metrics.csv`` gets a row per trial as it ends (flushed), and
    ``checkpoint.npz`` is written every ``save_every`` trials and at the end, with the world's
    random stream beside the learner (``background_save``: written by a thread while training
    goes on; the snapshot is still taken at the trial boundary). ``resume`` (a checkpoint
    written so) continues a run as if it had never stopped: the learner, its RNG, the world's
    RNG and the log (cut back to the checkpoint's trial) carry on, so a resumed run ends
    bit-identical to an uninterrupted one.

    ``use_fast``: run maze and peg trials in the compiled kernel when it can take them
    (``tdavq_ros.fast``: numba installed, ``TDAVQ_FAST`` not 0); the numbers are the same.
    ``on_fast`` is called with what ``fast.path`` returned (the fast path, whose ``steps``
    counts the steps it ran, or why there is none) before the first trial.
    """
    trials = cfg.trials if trials is None else trials
    extra: dict[str, Any] = {}
    if resume is not None:  # the learner from it, unless the caller has loaded it already
        agent = agent if agent is not None else load(resume, expect=cfg.learner)
        extra = read_extra(resume)
    agent = agent if agent is not None else cfg.make_agent(seed)
    own_world = world is None
    world = world if world is not None else cfg.make_world()
    if extra.get("world_rng") is not None:
        world.np_random.bit_generator.state = extra["world_rng"]
    first = agent.trial
    log = saver = None
    if out is not None:
        out = Path(out)
        log = TrialLog(out / METRICS, keep=first)
        if isinstance(agent, TDLearner):  # tile coding has no checkpoint
            saver = Autosaver(out / CHECKPOINT, background=background_save, before_write=log.sync)
    trainer = Trainer(
        agent,
        cfg.make_task(),
        cfg.max_steps,
        cfg.merge_every,
        budget=first + trials,
        log=log,
        saver=saver,
        save_every=save_every,
        extra_state=lambda: {"world_rng": world_rng(world), "seed": seed},
    )
    fast_path = fast.path(world, cfg.make_task(), agent, cfg.max_steps) if use_fast else None
    fast_run = None if isinstance(fast_path, str) else fast_path
    if on_fast is not None:
        on_fast(fast_path if use_fast else "use_fast=False")
    bar = progress_bar(trials, label or f"seed {seed}") if progress else None
    recent: deque[bool] = deque(maxlen=100)
    observe, step = trainer.observe, world.step
    try:
        for i in range(trials):
            opts = start_options(i) if start_options else None
            obs, info = world.reset(seed=seed if (i == 0 and first == 0) else None, options=opts)
            trainer.world_reset()
            u = observe(obs)
            if fast_run is not None and trainer.phase is Phase.RUNNING:
                fast_run.run_trial(trainer, info, obs)
            while trainer.phase is Phase.RUNNING:
                u = observe(step(u)[0])
            r = trainer.results[-1]
            recent.append(r.success)
            if bar is not None:
                bar.update(1)
                ok = sum(recent) / len(recent)
                bar.set_postfix_str(
                    f"success {ok:4.0%} cells {agent.n_cells:4d} eps {r.epsilon:.2f}"
                )
    finally:
        if bar is not None:
            bar.close()
        if saver is not None and agent.trial > saver.saved_trial and not agent.in_trial:
            trainer.save_now()
        trainer.close()
        if own_world:
            world.close()
    return agent, trainer.results
