"""A task file's planner section -> everything a run needs (task, learner, trial budget).

Task files are ROS 2 parameter files (``config/*.yaml``). The ``tdavq_planner`` section holds
dotted groups: ``task.*`` (TaskParams), ``learner.*`` (LearnerConfig, plus ``learner.kind`` =
tdavq | grid), ``grid.*`` (the uniform grid's low/high/cell, SI units), ``run.*`` (trials,
max_steps, merge_every). Unknown keys and wrong types stop with a message naming them.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tdavq_ros.core import TDAVQ, GridLearner, LearnerConfig
from tdavq_ros.training.tasks import Task, TaskParams

PLANNER_NODE = "tdavq_planner"
SIM_NODE = "tdavq_sim"
#: How the headless runner makes a world from a task file (a plugin, resolved by name, so that
#: nothing in tdavq_ros imports the simulator package).
DEFAULT_WORLD_FACTORY = "sim_bridge.worlds:from_param_file"
RUN_KEYS = {"trials": int, "max_steps": int, "merge_every": int}


def config_dir() -> Path:
    """The installed ``config/`` folder (ament share dir, pip data files, or the source tree)."""
    here = Path(__file__).resolve().parents[2] / "config"
    cands = [here]
    try:
        from ament_index_python.packages import get_package_share_directory

        cands.insert(0, Path(get_package_share_directory("tdavq_ros")) / "config")
    except Exception:  # no ament index: a pip install or the source tree
        pass
    import sys

    cands.append(Path(sys.prefix) / "share" / "tdavq_ros" / "config")
    for c in cands:
        if (c / "open_maze.yaml").is_file():
            return c
    raise FileNotFoundError(f"no tdavq_ros config folder found (looked in {cands})")


def resolve(name_or_path: str | os.PathLike[str]) -> Path:
    """A task file from a path, or a built-in task name (``critical_maze`` ...)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise FileNotFoundError(f"task file not found: {p}")
        return p
    built_in = config_dir() / f"{name_or_path}.yaml"
    if not built_in.is_file():
        names = sorted(f.stem for f in config_dir().glob("*.yaml"))
        raise FileNotFoundError(
            f"no task file or built-in task {name_or_path!r} (built-in: {', '.join(names)})"
        )
    return built_in


def read_params(path: str | os.PathLike[str], node: str) -> dict[str, Any]:
    """One node's ``ros__parameters`` from a ROS parameter file, flattened to dotted keys
    (as ROS 2 does for nested parameters). The sim node reads its section with this too."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"parameter file not found: {path}")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(doc, dict) or node not in doc:
        raise ValueError(f"{path}: no section '{node}:' (expected '{node}: ros__parameters: ...')")
    sec = doc[node]
    if not isinstance(sec, dict) or "ros__parameters" not in sec:
        raise ValueError(f"{path}: section '{node}' has no 'ros__parameters'")
    out: dict[str, Any] = {}

    def walk(d: dict[str, Any], prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v

    walk(sec["ros__parameters"] or {}, "")
    return out


@dataclass
class RunConfig:
    """Everything one training run needs; built by ``load`` or ``from_params``."""

    path: Path | None
    task: TaskParams
    learner: LearnerConfig
    learner_kind: str = "tdavq"
    grid: dict[str, tuple[float, ...]] = field(default_factory=dict)
    trials: int = 1000
    max_steps: int = 1000
    merge_every: int = 0
    world_overrides: dict[str, Any] = field(default_factory=dict)
    tiles: dict[str, Any] = field(default_factory=dict)  # tile coding: tile, n_tilings, traces

    @classmethod
    def from_params(cls, params: dict[str, Any], path: Path | None = None) -> RunConfig:
        where = f"{path}: " if path else ""
        groups: dict[str, dict[str, Any]] = {
            "task": {},
            "learner": {},
            "grid": {},
            "run": {},
            "tiles": {},
        }
        for key, v in params.items():
            head, _, rest = key.partition(".")
            if head not in groups or not rest:
                if head in ("use_sim_time",) or head.startswith("ros.") or head in PLANNER_ONLY:
                    continue
                raise ValueError(
                    f"{where}unknown parameter {key!r} (groups: task., learner., grid., run.)"
                )
            groups[head][rest] = v
        try:
            task = TaskParams.from_dict(groups["task"])
            t = Task(task)
            ld = dict(groups["learner"])
            kind = ld.pop("kind", "tdavq")
            if kind not in ("tdavq", "grid", "tiles"):
                raise ValueError(f"learner.kind must be tdavq, grid or tiles, got {kind!r}")
            for k in ("dim", "n_actions", "scale"):
                if k in ld:
                    raise ValueError(f"learner.{k} comes from the task; remove it")
            learner = LearnerConfig.from_dict(
                {**ld, "dim": t.dim, "n_actions": t.n_actions, "scale": t.scale}
            )
            run = {}
            for k, v in groups["run"].items():
                if k not in RUN_KEYS:
                    raise ValueError(
                        f"unknown parameter 'run.{k}' (known: "
                        f"{', '.join('run.' + n for n in RUN_KEYS)})"
                    )
                if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                    raise ValueError(f"run.{k} must be a non-negative integer, got {v!r}")
                run[k] = v
            grid = {}
            for k, v in groups["grid"].items():
                if k not in ("low", "high", "cell"):
                    raise ValueError(
                        f"unknown parameter 'grid.{k}' (known: grid.low, grid.high, grid.cell)"
                    )
                if (
                    not isinstance(v, list)
                    or len(v) != t.dim
                    or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)
                ):
                    raise ValueError(f"grid.{k} must be a list of {t.dim} numbers, got {v!r}")
                grid[k] = tuple(float(x) for x in v)
            if kind in ("grid", "tiles") and set(grid) != {"low", "high", "cell"}:
                raise ValueError(f"learner.kind {kind} needs grid.low, grid.high and grid.cell")
            tiles = dict(groups["tiles"])
            for k in tiles:
                if k not in ("tile", "n_tilings", "traces"):
                    raise ValueError(
                        f"unknown parameter 'tiles.{k}' (known: tiles.tile, "
                        "tiles.n_tilings, tiles.traces)"
                    )
            if "tile" in tiles:
                if not isinstance(tiles["tile"], list) or len(tiles["tile"]) != t.dim:
                    raise ValueError(f"tiles.tile must be a list of {t.dim} numbers")
                tiles["tile"] = tuple(float(x) for x in tiles["tile"])
        except (ValueError, TypeError) as e:
            raise ValueError(f"{where}{e}") from None
        return cls(
            path=path, task=task, learner=learner, learner_kind=kind, grid=grid, tiles=tiles, **run
        )

    def replace(self, **kw: Any) -> RunConfig:
        return dataclasses.replace(self, **kw)

    def with_learner(self, **kw: Any) -> RunConfig:
        return self.replace(learner=self.learner.replace(**kw))

    def make_task(self) -> Task:
        return Task(self.task)

    def make_agent(self, seed: int | None) -> Any:
        if self.learner_kind == "tiles":
            from tdavq_ros.core.tiles import TileSarsa

            tile = self.tiles.get("tile", self.grid["cell"])
            return TileSarsa(
                self.learner,
                self.grid["low"],
                self.grid["high"],
                tile,
                n_tilings=int(self.tiles.get("n_tilings", 8)),
                traces=str(self.tiles.get("traces", "replacing")),
                seed=seed,
            )
        if self.learner_kind == "grid":
            return GridLearner(
                self.learner, self.grid["low"], self.grid["high"], self.grid["cell"], seed=seed
            )
        return TDAVQ(self.learner, seed=seed)

    def make_world(self, factory: str = DEFAULT_WORLD_FACTORY) -> Any:
        """The world of this task file, made by a factory ``module:function(path, **over)``."""
        if self.path is None:
            raise ValueError("this configuration has no task file to build a world from")
        fn = load_entry_point(factory)
        return fn(self.path, max_steps=self.max_steps, **self.world_overrides)


#: Planner-node parameters that a headless run ignores (they configure the ROS node; the
#: planner's NODE_PARAMS must stay within this set, a test checks it).
PLANNER_ONLY = {
    "task_file",
    "control_rate",
    "speed",
    "stamped",
    "frame_id",
    "input_timeout",
    "stale_after",
    "reset_service",
    "checkpoint",
    "save_path",
    "max_trials",
    "exit_when_done",
    "snapshot_every",
    "seed",
    "control_loop",
    "fresh_only",
    "max_speed",
    "pose_type",
    "autostart",
    "max_future",
    "reset_mode",
    "reset_timeout",
    "save_every",
    "resume",
}


def load(path_or_name: str | os.PathLike[str]) -> RunConfig:
    """Read a task file (or built-in task name) into a RunConfig."""
    path = resolve(path_or_name)
    return RunConfig.from_params(read_params(path, PLANNER_NODE), path)


def load_entry_point(spec: str) -> Any:
    """``package.module:attribute`` -> the attribute (as Gymnasium's entry points do)."""
    mod, _, attr = spec.partition(":")
    if not mod or not attr:
        raise ValueError(f"entry point must look like 'module:attribute', got {spec!r}")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"cannot load world factory {spec!r}: {e}") from None
