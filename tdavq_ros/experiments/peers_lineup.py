"""Who runs in the peers comparison, on which tasks, with which trial budgets."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros.training import run_config

TASKS = {
    "critical_maze": {"trials": 5000, "quick": 60},
    "peg": {"file": "peg_in_hole", "trials": 10000, "quick": 60},
}
DQN_SHARE = (
    0.1  # DQN's fraction of the trial budget: ~0.6 ms per transition (see peers_dqn.run_dqn)
)
#: Learning steps timed per run, on the reference path, on a copy of the trained learner.
LEARN_TIMED = 2000
# rough cost of a step (us) per learner kind: only to start the longest runs first
COST = {"dqn": 650.0, "tiles": 90.0, "grid": 45.0, "tdavq": 5.0}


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


def peer_config(
    task: str, peer: Peer, budget: int, overrides: dict[str, float] | None = None
) -> run_config.RunConfig:
    """The run configuration a peer learns with on a task: the task file, the peer's share of
    the trial budget, epsilon decaying over 80 % of its trials, its learner settings (then
    ``overrides``), and its learner kind (DQN keeps the task's: it brings its own learner)."""
    trials = peer.trials(budget)
    cfg = task_config(task).replace(trials=trials)
    cfg = cfg.with_learner(epsilon_decay_trials=max(1, int(0.8 * trials)), **peer.learner)
    if overrides:
        cfg = cfg.with_learner(**overrides)
    if peer.kind in ("grid", "tiles"):
        cfg = cfg.replace(learner_kind=peer.kind, tiles=peer.tiles)
    return cfg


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


#: Issue 14's ablation: what in TD-AVQ makes it learn where the peers do not. The better tile
#: size per task in PEERS.md (earlier first success): 5 cells on the maze, 2 on the peg.
ABLATION_TILE = {"critical_maze": 5, "peg": 2}
EZ = {"exploration": "ez", "ez_mu": 2.0}


def ablation_for(task: str, dqn_share: float = DQN_SHARE) -> list[Peer]:
    """Persistence, exploration and partition taken apart: TD-AVQ with and without holding
    its action inside a cell, ez-greedy on TD-AVQ, the grid and tile coding. On the critical
    maze also the horizon: the grid and tile coding with ez-greedy and gamma = 0.99 per step
    (on the peg both already learn with ez-greedy at the task's gamma)."""
    cell = np.asarray(task_config(task).grid["cell"])
    k = ABLATION_TILE[task]
    tiles = {"tile": tuple(k * cell), "n_tilings": 8}
    long = {**EZ, "gamma": 0.99}
    maze = task == "critical_maze"
    return [
        Peer("TD-AVQ", "tdavq"),
        Peer(
            "TD-AVQ no persistence",
            "tdavq",
            learner={"persistence": "none"},
            note="re-decides every step inside a cell (an ablation)",
        ),
        Peer("TD-AVQ ez mu=2", "tdavq", learner=EZ),
        Peer("uniform grid", "grid"),
        Peer("grid ez mu=2", "grid", learner=EZ),
        Peer("grid ez mu=1.5", "grid", learner={**EZ, "ez_mu": 1.5}),
        *([Peer("grid ez mu=2 gamma=0.99", "grid", learner=long)] if maze else []),
        Peer(f"tiles {k}x ez mu=2", "tiles", learner=EZ, tiles=tiles),
        *(
            [Peer(f"tiles {k}x ez mu=2 gamma=0.99", "tiles", learner=long, tiles=tiles)]
            if maze
            else []
        ),
    ]


LINEUPS = {"peers": peers_for, "ablation": ablation_for}


def lineup_for(lineup: str, task: str, dqn_share: float = DQN_SHARE) -> list[Peer]:
    """The learners of a named lineup (``peers`` or ``ablation``) on a task."""
    if lineup not in LINEUPS:
        raise ValueError(f"unknown lineup {lineup!r} (known: {', '.join(LINEUPS)})")
    return LINEUPS[lineup](task, dqn_share)


def dqn_available() -> str | None:
    """None when DQN can run, else the reason (for reports and skipped tests)."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as e:
        return f"the baselines extra is not installed ({e.name}): pip install .[baselines]"
    return None


def budget(task: str, quick: bool = False, trials: dict[str, int] | None = None) -> int:
    """The task's trial budget: ``trials[task]`` if given, else the default (or quick) one."""
    spec = TASKS[task]
    n = (trials or {}).get(task) or (spec["quick"] if quick else spec["trials"])
    if n < 1:
        raise ValueError(f"trial budget for {task} must be >= 1, got {n}")
    return int(n)


def peer_dir(out: str | Path, task: str, peer: Peer) -> Path:
    return Path(out) / task / peer.name.replace(" ", "_").replace(",", "")
