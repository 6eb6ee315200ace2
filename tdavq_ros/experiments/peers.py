"""``tdavq experiment peers``: TD-AVQ beside the learners a user would otherwise pick.

Same worlds, tasks, rewards and trial budgets: TD-AVQ; the uniform grid with the same TD rule;
the grid with optimistic initial values (q_init = the goal reward: the textbook answer for sparse
rewards); tile-coded linear SARSA(lambda) at two tile sizes; and DQN (Stable-Baselines3, the
optional ``baselines`` extra) through the same task wrapper. Per (task, learner) and seed it
records the trials, the cost of a decision and of a learning step (median microseconds, timed in
the same run), memory, and wall time; ``PEERS.md`` has the table, one figure per task the
learning curves.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.experiments.paper import SOLVED, summarize
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import train
from tdavq_ros.training.trial_log import TrialResult

TASKS = {
    "critical_maze": {"trials": 5000, "quick": 60},
    "peg": {"file": "peg_in_hole", "trials": 10000, "quick": 60},
}
DQN_SHARE = 0.1  # DQN's fraction of the trial budget: ~0.6 ms per transition (see _run_dqn)
# rough cost of a step (us) per learner kind: only to start the longest runs first
_COST = {"dqn": 650.0, "tiles": 90.0, "grid": 45.0, "tdavq": 5.0}


@dataclass
class Peer:
    name: str
    kind: str  # tdavq | grid | tiles | dqn
    learner: dict[str, Any] = field(default_factory=dict)
    tiles: dict[str, Any] = field(default_factory=dict)
    trial_share: float = 1.0  # fraction of the task's trial budget (DQN may need fewer)
    note: str = ""

    def trials(self, budget: int) -> int:
        return max(1, int(budget * self.trial_share))


def task_config(task: str) -> run_config.RunConfig:
    """The run configuration of a peers task (its file in config/)."""
    return run_config.load(TASKS[task].get("file", task))


def peers_for(task: str, dqn_share: float = DQN_SHARE) -> list[Peer]:
    """The learners compared on a task (tile sizes in world units: 2 and 5 cells of the grid)."""
    if not 0.0 < dqn_share <= 1.0:
        raise ValueError(f"dqn_share must be in (0, 1], got {dqn_share}")
    cfg = task_config(task)
    cell = np.asarray(cfg.grid["cell"])
    g = cfg.task.goal_reward
    return [
        Peer("TD-AVQ", "tdavq"),
        Peer("uniform grid", "grid"),
        Peer("grid, optimistic", "grid", learner={"q_init": g}, note=f"q_init = goal reward ({g})"),
        Peer("tiles 2x", "tiles", tiles={"tile": tuple(2 * cell), "n_tilings": 8}),
        Peer("tiles 5x", "tiles", tiles={"tile": tuple(5 * cell), "n_tilings": 8}),
        Peer(
            "DQN",
            "dqn",
            trial_share=dqn_share,
            note="" if dqn_share == 1.0 else f"{dqn_share:.0%} of the trial budget (CPU time)",
        ),
    ]


def dqn_available() -> str | None:
    """None when DQN can run, else the reason (for reports and skipped tests)."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as e:
        return f"the baselines extra is not installed ({e.name}): pip install .[baselines]"
    return None


def _timed_step(agent: Any, every: int, samples: list[int]) -> Callable[..., int]:
    """Wrap agent.step so one call in ``every`` is timed (ns), without slowing the rest."""
    step = agent.step
    clock = time.perf_counter_ns
    n = [0]

    def timed(g: float, x: Any, terminal: bool = False, bumped: bool = False) -> int:
        n[0] += 1
        if n[0] % every:
            return step(g, x, terminal, bumped)
        t0 = clock()
        u = step(g, x, terminal, bumped)
        samples.append(clock() - t0)
        return u

    return timed


def budget(task: str, quick: bool = False, trials: dict[str, int] | None = None) -> int:
    """The task's trial budget: ``trials[task]`` if given, else the default (or quick) one."""
    spec = TASKS[task]
    n = (trials or {}).get(task) or (spec["quick"] if quick else spec["trials"])
    if n < 1:
        raise ValueError(f"trial budget for {task} must be >= 1, got {n}")
    return int(n)


def _peer_dir(out: str | Path, task: str, peer: Peer) -> Path:
    return Path(out) / task / peer.name.replace(" ", "_").replace(",", "")


def run_peer(
    task: str,
    pi: int,
    seed: int,
    out: str,
    trials: int,
    dqn_share: float = DQN_SHARE,
    resume: bool = False,
    overrides: dict[str, float] | None = None,
) -> dict[str, Any]:
    """One (task, learner, seed) run of ``trials`` budget trials; its summary.json is written
    at the end (with ``resume``, a finished run with the same trial count is read back)."""
    peer = peers_for(task, dqn_share)[pi]
    cfg = task_config(task)
    trials = peer.trials(trials)
    cfg = cfg.replace(trials=trials)
    cfg = cfg.with_learner(epsilon_decay_trials=max(1, int(0.8 * trials)), **peer.learner)
    if overrides:
        cfg = cfg.with_learner(**overrides)
    d = _peer_dir(out, task, peer) / f"seed{seed}"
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
        return _run_dqn(cfg, peer, task, seed, d, overrides=overrides)
    if peer.kind != "tdavq":
        cfg = cfg.replace(learner_kind=peer.kind, tiles=peer.tiles)
    t0 = time.perf_counter()
    agent = cfg.make_agent(seed)
    world = cfg.make_world()
    task_obj = cfg.make_task()
    learn_ns: list[int] = []
    agent.step = _timed_step(agent, 25, learn_ns)
    try:
        agent, results = train(cfg, seed=seed, agent=agent, world=world)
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
        time.perf_counter() - t0,
        learn_ns,
        decide_ns,
        overrides,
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
) -> dict[str, Any]:
    """The run's summary (``summarize`` + the peers fields) and its per-trial arrays, on disk."""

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
    )
    np.save(d / "steps.npy", np.array([r.steps for r in results]))
    np.save(d / "success.npy", np.array([r.success for r in results]))
    (d / "summary.json").write_text(json.dumps(s))
    return s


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


DQN_ENVS = 4  # worlds stepped side by side: one batched forward pass for all of them


def _run_dqn(
    cfg: run_config.RunConfig,
    peer: Peer,
    task: str,
    seed: int,
    d: Path,
    n_envs: int = DQN_ENVS,
    overrides: dict[str, float] | None = None,
) -> dict[str, Any]:
    """DQN (Stable-Baselines3) on the task wrapper, stopped after the trial budget.

    Exploration follows the tabular learners' schedule in trials (``LearnerConfig.epsilon`` of
    the number of finished trials), not SB3's schedule in steps: the trial count is what the
    comparison holds equal. ``n_envs`` worlds run side by side (SB3's DummyVecEnv) with one
    gradient step per 4 transitions, as SB3's default with one world (``train_freq=4``); the
    learning-step cost is reported per transition. One gradient step costs ~2 ms on this
    machine (torch's per-op overhead on a 64x64 MLP), so DQN is ~0.6 ms per transition.
    """
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    worlds = [cfg.make_world() for _ in range(n_envs)]
    venv = DummyVecEnv(
        [lambda w=w: gym.wrappers.RecordEpisodeStatistics(TaskEnv(w, cfg)) for w in worlds]
    )
    trials = cfg.trials
    rows: list[tuple[int, float, bool]] = []
    learn_ns: list[int] = []

    class Stop(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t = time.perf_counter_ns()

        def _on_step(self) -> bool:
            now = time.perf_counter_ns()
            if self.n_calls % 25 == 0:
                learn_ns.append((now - self.t) // n_envs)
            self.t = now
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done and len(rows) < trials:
                    ep = info.get("episode", {})
                    rows.append(
                        (
                            int(ep.get("l", 0)),
                            float(ep.get("r", 0.0)),
                            bool(info.get("success", False)),
                        )
                    )
            return len(rows) < trials

    t0 = time.perf_counter()
    model = DQN(
        "MlpPolicy",
        venv,
        seed=seed,
        learning_rate=1e-3,
        buffer_size=50_000,
        learning_starts=1000,
        batch_size=64,
        gamma=cfg.learner.gamma,
        train_freq=4,  # vector steps: 4 * n_envs transitions ...
        gradient_steps=n_envs,  # ... then n_envs gradient steps: 1 per 4 transitions
        target_update_interval=500,
        policy_kwargs={"net_arch": [64, 64]},
        device="cpu",
        verbose=0,
    )
    model.exploration_schedule = lambda _progress: cfg.learner.epsilon(len(rows))
    # an upper bound (every trial at the step limit, n_envs trials cut short at the end): the
    # callback stops at the trial budget; nothing else reads the step schedule
    model.learn(total_timesteps=(trials + n_envs) * cfg.max_steps, callback=Stop())
    wall = time.perf_counter() - t0
    env = TaskEnv(worlds[0], cfg)
    obs, _ = env.reset()
    clock = time.perf_counter_ns
    ts = []
    for _ in range(500):
        t1 = clock()
        a, _ = model.predict(obs, deterministic=True)
        ts.append(clock() - t1)
        obs, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            obs, _ = env.reset()
    for w in worlds:
        w.close()
    params = sum(p.numel() for p in model.policy.q_net.parameters())
    res = [TrialResult(i + 1, n, r, ok, params, float("nan")) for i, (n, r, ok) in enumerate(rows)]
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
        float(np.median(ts)),
        overrides,
    )


class TaskEnv:
    """A Gymnasium env of world + task: observation = the scaled state vector, reward and
    termination from the task, truncation at the run's max_steps. Built lazily as a subclass
    of gymnasium.Env so that importing this module needs no gymnasium."""

    def __new__(cls, world: Any, cfg: run_config.RunConfig) -> Any:
        import gymnasium as gym
        from gymnasium import spaces

        task = cfg.make_task()
        inv = 1.0 / np.asarray(task.scale, dtype=np.float64)

        class _Env(gym.Env):
            def __init__(self) -> None:
                self.observation_space = spaces.Box(-np.inf, np.inf, (task.dim,), np.float32)
                self.action_space = spaces.Discrete(task.n_actions)
                self.n = 0

            def reset(self, *, seed: int | None = None, options: dict | None = None):
                super().reset(seed=seed)
                obs, _ = world.reset(seed=seed, options=options)
                self.n = 0
                return (task.reset(obs) * inv).astype(np.float32), {}

            def step(self, action: int):
                obs = world.step(int(action))[0]
                x, g, done, _ = task.step(obs)
                self.n += 1
                trunc = not done and self.n >= cfg.max_steps
                return (x * inv).astype(np.float32), g, done, trunc, {"success": done}

        return _Env()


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
    (a probe beyond the task file); names the bad item on error."""
    from dataclasses import fields

    from tdavq_ros.core import LearnerConfig

    numeric = {
        f.name: int if f.type == "int" else float
        for f in fields(LearnerConfig)
        if f.type in ("float", "int") and f.name not in ("dim", "n_actions")  # the task's
    }
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep or name not in numeric:
                raise ValueError
            out[name] = numeric[name](value)
        except ValueError:
            raise ValueError(
                f"bad learner setting {item!r}: expected name=number with a name in "
                f"{', '.join(sorted(numeric))}"
            ) from None
    return out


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
) -> Path:
    """Every (task, learner, seed) in a process pool, the longest runs first; PEERS.md.

    ``learners`` picks some of the learners by name (default: all of them)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = tasks or list(TASKS)
    for t in tasks:
        if t not in TASKS:
            raise ValueError(f"unknown task {t!r} for peers (known: {', '.join(TASKS)})")
    budgets = {t: budget(t, quick, trials) for t in tasks}
    lineup = {t: peers_for(t, dqn_share) for t in tasks}
    max_steps = {t: task_config(t).max_steps for t in tasks}

    def cost(job: tuple[str, int, int]) -> float:
        t, pi, _ = job
        p = lineup[t][pi]
        return _COST[p.kind] * p.trials(budgets[t]) * max_steps[t]

    names = [p.name for p in lineup[tasks[0]]]
    chosen = learners or names
    for name in chosen:
        if name not in names:
            raise ValueError(f"unknown learner {name!r} for peers (known: {', '.join(names)})")
    jobs_list = [
        (t, pi, s)
        for t in tasks
        for pi, p in enumerate(lineup[t])
        if p.name in chosen
        for s in range(seeds)
    ]
    jobs_list.sort(key=cost, reverse=True)
    t0 = time.perf_counter()
    results = []
    from tdavq_ros.training.progress import Progress

    bar = Progress(len(jobs_list), "peers")
    with ProcessPoolExecutor(max_workers=jobs or os.cpu_count() or 1) as pool:
        futs = [
            pool.submit(run_peer, t, pi, s, str(out), budgets[t], dqn_share, resume, overrides)
            for t, pi, s in jobs_list
        ]
        for f in as_completed(futs):
            r = f.result()
            results.append(r)
            bar.update(len(results), f"{r['task']} {r['peer']} seed {r['seed']}", force=True)
    wall = time.perf_counter() - t0
    (out / "peers.json").write_text(json.dumps(results, indent=1))
    return _report(out, tasks, results, wall, seeds, quick, budgets, dqn_share, overrides)


def _happened(rows: list[dict[str, Any]], key: str) -> list[float]:
    """A per-seed number over the seeds that have it (None, NaN or -1: never happened)."""
    return [r[key] for r in rows if r.get(key) is not None and r[key] == r[key] and r[key] != -1]


def _med(rows: list[dict[str, Any]], key: str, fmt: str = "{:.0f}", counted: bool = False) -> str:
    """Median of a per-seed number over the seeds that have it; ``counted`` adds how many
    seeds that is, e.g. ``779 (4/5)``."""
    v = _happened(rows, key)
    if not v:
        return "–"
    text = fmt.format(np.median(v))
    return f"{text} ({len(v)}/{len(rows)})" if counted and len(v) < len(rows) else text


def verdict(rows: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Sentences from the measured rows: who solved most seeds, and every place a peer beats
    TD-AVQ (more seeds solved; as many and 90 % reached sooner or fewer steps; or 90 % reached
    sooner somewhere though not held)."""
    if not rows:
        return []

    def n_solved(name: str) -> int:
        return sum(r["solved"] for r in rows[name])

    def median(name: str, key: str) -> float:
        v = _happened(rows[name], key)
        return float(np.median(v)) if v else float("nan")

    best = max(rows, key=n_solved)
    top = [n for n in rows if n_solved(n) == n_solved(best)]
    n = len(rows[best])
    if n_solved(best) == 0:
        out = ["No learner solved a seed."]
    else:
        out = [f"Most seeds solved: {', '.join(top)} ({n_solved(best)}/{n})."]
    td = "TD-AVQ"
    if td not in rows:
        return out
    wins = []
    for name in rows:
        if name == td:
            continue
        a, b = n_solved(name), n_solved(td)
        t_p, t_td = median(name, "trial_90pct"), median(td, "trial_90pct")
        if a > b:
            wins.append(f"{name} solves more seeds ({a} vs {b})")
        elif a < b and t_p < t_td:  # reached 90 % somewhere, sooner, without holding it
            k = sum(r["trial_90pct"] >= 0 for r in rows[name])
            wins.append(
                f"{name} reaches 90 % sooner in {k}/{len(rows[name])} seeds (trial {t_p:.0f} vs "
                f"{t_td:.0f}) but holds it in fewer ({a} solved vs {b})"
            )
        elif a == b > 0:
            if t_p < t_td:
                wins.append(f"{name} reaches 90 % sooner (trial {t_p:.0f} vs {t_td:.0f})")
            s_p = float(np.median([r["final_steps"] for r in rows[name] if r["solved"]]))
            s_td = float(np.median([r["final_steps"] for r in rows[td] if r["solved"]]))
            if s_p < s_td:
                wins.append(f"{name} ends with shorter trials ({s_p:.0f} vs {s_td:.0f} steps)")
    if wins:
        out.append("Where a peer beats TD-AVQ: " + "; ".join(wins) + ".")
    else:
        out.append("No peer beats TD-AVQ on seeds solved, trials to 90 % or final steps here.")
    return out


def _report(
    out: Path,
    tasks: list[str],
    results: list[dict[str, Any]],
    wall: float,
    seeds: int,
    quick: bool,
    budgets: dict[str, int],
    dqn_share: float = DQN_SHARE,
    overrides: dict[str, float] | None = None,
) -> Path:
    lines = [
        "# TD-AVQ and its peers",
        "",
        f"{seeds} seeds per learner{' (quick mode)' if quick else ''}; wall time "
        f"{wall / 60:.1f} min for this invocation, "
        f"{sum(r.get('wall_s', 0.0) for r in results) / 60:.0f} core-minutes summed over the "
        f"runs ({sum(bool(r.get('resumed')) for r in results)} of {len(results)} read back "
        "from an earlier invocation with --resume). "
        f"Solved: success ≥ {SOLVED:.0%} over a seed's last 100 trials. Medians over seeds; "
        "costs measured in the same run (µs, median). Every learner's exploration decays "
        "linearly over 80 % of its trials."
        + (
            " Learner settings changed from the task files for every learner: "
            + ", ".join(f"{k} = {v:g}" for k, v in overrides.items())
            + "."
            if overrides
            else ""
        ),
        "",
        "Decision: one greedy action on states of a rollout. Learning step: the learner's "
        "step (choose the next action and update), timed on every 25th step; for DQN one "
        "vector step of 4 worlds per transition, whose gradient step (one per 4 transitions) "
        "mostly falls outside the median. All-in: the run's wall time per transition, world, "
        "task and every update included — the amortised cost, comparable across learners.",
        "",
    ]
    for task in tasks:
        lines += [
            f"## {task}",
            "",
            f"Trial budget {budgets[task]} (at most {task_config(task).max_steps} steps each).",
            "",
            "| learner | trials | solved | last-100 success | first success | 90 % at trial "
            "| final steps (solved) | memory | decision µs | learning step µs | all-in µs/step "
            "| wall s/seed | note |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        series: dict[str, list[np.ndarray]] = {}
        rows: dict[str, list[dict[str, Any]]] = {}
        for peer in peers_for(task, dqn_share):
            rs = sorted(
                (r for r in results if r["task"] == task and r["peer"] == peer.name),
                key=lambda r: r["seed"],
            )
            if not rs:
                continue
            if "skipped" in rs[0]:
                lines.append(
                    f"| {peer.name} | – | – | – | – | – | – | – | – | – | – | skipped: "
                    f"{rs[0]['skipped']} |"
                )
                continue
            for r in rs:
                r["all_in_us"] = r["wall_s"] / max(r["total_steps"], 1) * 1e6
            rows[peer.name] = rs
            solved = [r for r in rs if r["solved"]]
            lines.append(
                f"| {peer.name} | {rs[0]['trials']} | {len(solved)}/{len(rs)} | "
                f"{_med(rs, 'success_last100', '{:.0%}')} | "
                f"{_med(rs, 'first_success', counted=True)} | "
                f"{_med(rs, 'trial_90pct', counted=True)} | "
                f"{_med(solved, 'final_steps')} | {_med(rs, 'memory')} "
                f"{rs[0]['memory_kind']} | {_med(rs, 'decide_us', '{:.1f}')} | "
                f"{_med(rs, 'learn_us', '{:.1f}')} | {_med(rs, 'all_in_us', '{:.1f}')} | "
                f"{_med(rs, 'wall_s')} | {peer.note} |"
            )
            d = _peer_dir(out, task, peer)
            series[peer.name] = [
                np.load(d / f"seed{r['seed']}" / "success.npy").astype(float) for r in rs
            ]
        lines += ["", *verdict(rows)]
        fig = out / f"peers_{task}.png"
        plots.curves(series, fig, f"{task}: success over 100 trials", "success rate", window=100)
        cost_fig = out / f"peers_{task}_costs.png"
        plots.costs(
            {
                n: (
                    float(np.median([r["decide_us"] for r in rs])),
                    float(np.median([r["learn_us"] for r in rs])),
                )
                for n, rs in rows.items()
            },
            cost_fig,
            f"{task}: cost per decision and per learning step",
            budget_us=1000.0,
            budget_label="1 kHz control period",
        )
        lines += ["", f"![{task}]({fig.name})", "", f"![{task} costs]({cost_fig.name})", ""]
    path = out / "PEERS.md"
    path.write_text("\n".join(lines) + "\n")
    return path
