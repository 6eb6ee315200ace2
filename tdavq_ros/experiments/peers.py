"""``tdavq experiment peers``: TD-AVQ beside the learners a user would otherwise pick.

Same worlds, tasks, rewards and trial budgets: TD-AVQ; the uniform grid with the same TD rule;
the grid with optimistic initial values (q_init = the goal reward: the textbook answer for sparse
rewards); tile-coded linear SARSA(lambda) at two tile sizes; and DQN (Stable-Baselines3, the
optional ``baselines`` extra) through the same task wrapper. Per (task, learner) and seed it
records the trials, the cost of a decision and of a learning step (median microseconds), memory,
the path the run took and its wall time; ``PEERS.md`` has the table, one figure per task the
learning curves.

The learning run takes the compiled fast path where it can (``tdavq_ros.fast``: the same
numbers). The learner's Python step is then timed apart, on the reference path: on a copy of
the trained learner, over ``LEARN_TIMED`` steps of further trials (``learning_cost``), so the
run itself is neither slowed nor changed. (Until 2026-12-18 one in 25 of the run's own steps
was timed, which kept every run on the reference path.)
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros.experiments.backend import Run, execute
from tdavq_ros.experiments.runs import summarize
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import train
from tdavq_ros.training.trial_log import TrialResult

from .peers_dqn import run_dqn
from .peers_lineup import (
    COST,
    DQN_SHARE,
    LEARN_TIMED,
    TASKS,
    Peer,
    budget,
    dqn_available,
    lineup_for,
    peer_config,
    peer_dir,
    peers_for,  # noqa: F401 (re-exported)
    task_config,
)
from .peers_report import verdict, write_report  # noqa: F401 (re-exported)


def _timed_step(agent: Any, samples: list[int]) -> Callable[..., int]:
    """Wrap agent.step so each call is timed (ns) into ``samples``."""
    step = agent.step
    clock = time.perf_counter_ns

    def timed(g: float, x: Any, terminal: bool = False, bumped: bool = False) -> int:
        t0 = clock()
        u = step(g, x, terminal, bumped)
        samples.append(clock() - t0)
        return u

    return timed


def run_peer(
    task: str,
    pi: int,
    seed: int,
    out: str,
    trials: int,
    dqn_share: float = DQN_SHARE,
    resume: bool = False,
    overrides: dict[str, float] | None = None,
    lineup: str = "peers",
) -> dict[str, Any]:
    """One (task, learner, seed) run of ``trials`` budget trials; its summary.json is written
    at the end (with ``resume``, a finished run with the same trial count is read back)."""
    peer = lineup_for(lineup, task, dqn_share)[pi]
    cfg = peer_config(task, peer, trials, overrides)
    trials = cfg.trials
    d = peer_dir(out, task, peer) / f"seed{seed}"
    if resume and (d / "summary.json").exists():
        old = json.loads((d / "summary.json").read_text())
        same = old.get("trials") == trials and old.get("overrides", {}) == (overrides or {})
        if same or ("skipped" in old and dqn_available()):
            return {**old, "resumed": True}
    d.mkdir(parents=True, exist_ok=True)
    if peer.kind == "dqn":
        why = dqn_available()
        if why:
            r = {"peer": peer.name, "task": task, "seed": seed, "skipped": why}
            (d / "summary.json").write_text(json.dumps(r))
            return r
        res, params, wall, learn_ns, decide_ns = run_dqn(cfg, seed)
        return _finish(
            cfg,
            peer,
            task,
            seed,
            d,
            res,
            params,
            "parameters",
            wall,
            learn_ns,
            decide_ns,
            overrides,
        )
    t0 = time.perf_counter()
    agent = cfg.make_agent(seed)
    world = cfg.make_world()
    task_obj = cfg.make_task()
    taken: list[Any] = []
    try:
        agent, results = train(cfg, seed=seed, agent=agent, world=world, on_fast=taken.append)
        wall = time.perf_counter() - t0
        learn_ns = learning_cost(cfg, agent, world)
        decide_ns = _decision_cost(agent, world, task_obj)
    finally:
        world.close()
    memory = {"tdavq": "cells", "grid": "cells", "tiles": "weights touched"}[peer.kind]
    return _finish(
        cfg,
        peer,
        task,
        seed,
        d,
        results,
        agent.n_cells,
        memory,
        wall,
        learn_ns,
        decide_ns,
        overrides,
        path=path_taken(taken[0], results),
    )


def _finish(
    cfg: run_config.RunConfig,
    peer: Peer,
    task: str,
    seed: int,
    d: Path,
    results: list[TrialResult],
    memory: int,
    memory_kind: str,
    wall: float,
    learn_ns: list[int],
    decide_ns: float,
    overrides: dict[str, float] | None,
    path: str = "reference",
) -> dict[str, Any]:
    """The run's summary (``summarize`` + the peers fields) and its per-trial arrays, on disk.
    ``path``: how the learning run was stepped ("compiled" or "reference"); ``wall`` is its
    time alone (the costs are timed after it)."""

    class _Memory:
        n_cells = memory

    s = summarize(cfg, results, _Memory(), wall)
    s.update(
        peer=peer.name,
        task=task,
        seed=seed,
        memory=memory,
        memory_kind=memory_kind,
        learn_us=float(np.median(learn_ns)) / 1e3 if learn_ns else float("nan"),
        decide_us=decide_ns / 1e3,
        note=peer.note,
        overrides=overrides or {},
        gamma=cfg.learner.gamma,
        exploration=cfg.learner.exploration,
        ez_mu=cfg.learner.ez_mu,
        persistence=cfg.learner.persistence,
        path=path,
    )
    np.save(d / "steps.npy", np.array([r.steps for r in results]))
    np.save(d / "success.npy", np.array([r.success for r in results]))
    (d / "summary.json").write_text(json.dumps(s))
    return s


def path_taken(fast_path: Any, results: list[TrialResult]) -> str:
    """ "compiled" when the fast path ran every step of the run, "reference" when it ran none
    (or there was none), else "compiled k%" (a maze table that turned out unusable hands the
    rest of the run to the reference path)."""
    steps = sum(r.steps for r in results)
    ran = 0 if isinstance(fast_path, str) else fast_path.steps
    if ran >= steps:
        return "compiled" if steps else "reference"
    return f"compiled {ran / steps:.0%}" if ran else "reference"


def learning_cost(cfg: run_config.RunConfig, agent: Any, world: Any) -> list[int]:
    """ns of the learner's own ``step`` (choose the next action and update), each of about
    ``LEARN_TIMED`` steps timed, on the reference path: further trials of a copy of the
    trained learner (exploring as it would next), in the run's world. The learner is left as
    it was."""
    a = copy.deepcopy(agent)
    samples: list[int] = []
    a.step = _timed_step(a, samples)
    for _ in range(LEARN_TIMED):  # a trial takes at least one step
        if len(samples) >= LEARN_TIMED:
            break
        try:
            train(cfg, trials=1, agent=a, world=world, use_fast=False)
        except ValueError:  # a state the copy refuses: the run's results stand; time no more
            break
    return samples


def _decision_cost(agent: Any, world: Any, task: Any, n: int = 2000) -> float:
    """Median ns of one greedy decision on states seen along a few rollouts."""
    obs, _ = world.reset()
    states = []
    for _ in range(n):
        x = task.state(obs)
        states.append(x)
        obs = world.step(int(agent.greedy_action(x)))[0]
    clock = time.perf_counter_ns
    ts = []
    for x in states:
        t0 = clock()
        agent.greedy_action(x)
        ts.append(clock() - t0)
    return float(np.median(ts))


def parse_trials(text: str | None) -> dict[str, int]:
    """``critical_maze=3000,peg=5000`` -> {task: budget}; names the bad part on error."""
    out: dict[str, int] = {}
    for part in filter(None, (p.strip() for p in (text or "").split(","))):
        name, sep, value = part.partition("=")
        if not sep or name not in TASKS or not value.isdigit() or int(value) < 1:
            raise ValueError(
                f"bad trial budget {part!r}: expected task=N with a task in {', '.join(TASKS)}"
            )
        out[name] = int(value)
    return out


def parse_overrides(items: list[str] | None) -> dict[str, float]:
    """``["gamma=0.99"]`` -> {"gamma": 0.99}: numeric learner parameters set for every learner
    (a probe beyond the task file), checked against their declaration; names the bad item."""
    from tdavq_ros.core import LearnerConfig, schema

    numeric = {
        n: (fs, schema.kind(fs[0]))
        for n, fs in schema.params(LearnerConfig).items()
        if schema.kind(fs[0]) in ("float", "int")
    }
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep or name not in numeric:
                raise ValueError
            (f, spec), k = numeric[name]
            v = int(value) if k == "int" else float(value)
        except ValueError:
            raise ValueError(
                f"bad learner setting {item!r}: expected name=number with a name in "
                f"{', '.join(sorted(numeric))}"
            ) from None
        out[name] = schema.coerce(name, k, spec, v)
    return out


def select_runs(
    peers: dict[str, list[Peer]], learners: list[str] | None, seeds: int
) -> list[tuple[str, int, int]]:
    """(task, learner index, seed) of every run: all learners of each task's lineup, or those
    named in ``learners`` (a name may belong to one task only, e.g. a tile size chosen per
    task); a name no task has is refused."""
    known = list(dict.fromkeys(p.name for lineup in peers.values() for p in lineup))
    for name in learners or []:
        if name not in known:
            raise ValueError(f"unknown learner {name!r} for peers (known: {', '.join(known)})")
    return [
        (t, pi, s)
        for t, lineup in peers.items()
        for pi, p in enumerate(lineup)
        if not learners or p.name in learners
        for s in range(seeds)
    ]


def run_peers(
    seeds: int,
    out: str | os.PathLike[str],
    tasks: list[str] | None = None,
    jobs: int | None = None,
    quick: bool = False,
    trials: dict[str, int] | None = None,
    dqn_share: float = DQN_SHARE,
    resume: bool = False,
    learners: list[str] | None = None,
    overrides: dict[str, float] | None = None,
    backend: str = "local",
    address: str | None = None,
    lineup: str = "peers",
) -> Path:
    """Every (task, learner, seed) on a backend (experiments.backend), the longest runs first;
    PEERS.md (ABLATION.md for the ablation lineup). ``learners`` picks some of the learners by
    name (default: all of them)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = tasks or list(TASKS)
    for t in tasks:
        if t not in TASKS:
            raise ValueError(f"unknown task {t!r} for peers (known: {', '.join(TASKS)})")
    budgets = {t: budget(t, quick, trials) for t in tasks}
    peers = {t: lineup_for(lineup, t, dqn_share) for t in tasks}
    max_steps = {t: task_config(t).max_steps for t in tasks}

    def cost(job: tuple[str, int, int]) -> float:
        t, pi, _ = job
        p = peers[t][pi]
        return COST[p.kind] * p.trials(budgets[t]) * max_steps[t]

    jobs_list = select_runs(peers, learners, seeds)
    t0 = time.perf_counter()
    runs = [
        Run(
            f"{t} {peers[t][pi].name} seed {s}",
            run_peer,
            (t, pi, s, str(out), budgets[t], dqn_share, resume, overrides, lineup),
            cost=cost((t, pi, s)),
        )
        for t, pi, s in jobs_list
    ]
    done = execute(runs, backend, jobs, address, label="peers")
    results = [r for r in done if "error" not in r]
    for r in done:
        if "error" in r:
            print(f"peers: {r['run']} failed: {r['error']}")
    wall = time.perf_counter() - t0
    (out / "peers.json").write_text(json.dumps(results, indent=1))
    return write_report(
        out, tasks, results, wall, seeds, quick, budgets, dqn_share, overrides, lineup
    )
