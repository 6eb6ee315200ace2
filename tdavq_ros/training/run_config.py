"""A task file's planner section -> everything a run needs (task, learner, trial budget).

Task files are ROS 2 parameter files (``config/*.yaml``). The ``tdavq_planner`` section holds
dotted groups: ``task.*`` (TaskParams), ``learner.*`` (LearnerConfig, plus ``learner.kind`` =
tdavq | grid), ``grid.*`` (the uniform grid's low/high/cell, SI units), ``run.*`` (trials,
max_steps, merge_every). Unknown keys and wrong types stop with a message naming them.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tdavq_ros.core import TDAVQ, GridLearner, LearnerConfig
from tdavq_ros.core.schema import build, check, setting, specs
from tdavq_ros.core.tiles import TileParams
from tdavq_ros.training.settings import PlannerSettings
from tdavq_ros.training.tasks import Task, TaskParams

PLANNER_NODE = "tdavq_planner"
SIM_NODE = "tdavq_sim"
#: How the headless runner makes a world from a task file (a plugin, resolved by name, so that
#: nothing in tdavq_ros imports the simulator package).
DEFAULT_WORLD_FACTORY = "sim_bridge.worlds:from_param_file"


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


@dataclass(frozen=True)
class RunParams:
    """A run's budget and merge schedule (task files: ``run.*``)."""

    trials: int = setting(1000, "trials in a run", ge=0)
    max_steps: int = setting(1000, "step limit of a trial (decisions)", ge=1)
    merge_every: int = setting(0, "merge the codebook every N trials (0 = never)", ge=0,
                               runtime=True)  # fmt: skip

    def __post_init__(self) -> None:
        check(self, "run.")


@dataclass(frozen=True)
class GridParams:
    """The uniform grid (and the tile coder's box) in SI units (task files: ``grid.*``)."""

    low: tuple[float, ...] = setting((), "grid and tile-coding box: lower corner, SI")
    high: tuple[float, ...] = setting((), "grid and tile-coding box: upper corner, SI")
    cell: tuple[float, ...] = setting((), "grid cell size per dimension, SI", gt=0.0)

    def __post_init__(self) -> None:
        check(self, "grid.")


@dataclass(frozen=True)
class LearnerKind:
    """Which learner a task file runs (``learner.kind``)."""

    kind: str = setting(
        "tdavq", "tdavq (adaptive codebook), grid (uniform-grid control) or tiles (tile coding)",
        choices=("tdavq", "grid", "tiles"),
    )  # fmt: skip

    def __post_init__(self) -> None:
        check(self, "learner.")


def lacks_grid(kind: str, grid: dict[str, Any]) -> bool:
    """A grid or tile-coding learner without all of ``grid.low``, ``grid.high`` and
    ``grid.cell`` (its cells and the tile coder's box)."""
    return kind in ("grid", "tiles") and set(grid) != {"low", "high", "cell"}


#: The task-file groups: ``<group>.<name>`` -> the dataclasses that declare them.
GROUPS: dict[str, tuple[type, ...]] = {
    "task": (TaskParams,),
    "learner": (LearnerKind, LearnerConfig),
    "run": (RunParams,),
    "grid": (GridParams,),
    "tiles": (TileParams,),
}


@dataclass
class RunConfig:
    """Everything one training run needs; built by ``load`` or ``from_params``."""

    path: Path | None
    task: TaskParams
    learner: LearnerConfig
    learner_kind: str = LearnerKind.kind
    grid: dict[str, tuple[float, ...]] = field(default_factory=dict)
    trials: int = RunParams.trials
    max_steps: int = RunParams.max_steps
    merge_every: int = RunParams.merge_every
    world_overrides: dict[str, Any] = field(default_factory=dict)
    tiles: dict[str, Any] = field(default_factory=dict)  # tile coding: tile, n_tilings, traces

    @classmethod
    def from_params(cls, params: dict[str, Any], path: Path | None = None) -> RunConfig:
        """From a task file's flat dotted keys (the planner's own settings are skipped); a bad
        or unknown key raises ValueError naming it."""
        where = f"{path}: " if path else ""
        groups: dict[str, dict[str, Any]] = {g: {} for g in GROUPS}
        node_keys = set(specs(PlannerSettings))
        for key, v in params.items():
            head, _, rest = key.partition(".")
            if head not in groups or not rest:
                if key in node_keys or key == "use_sim_time" or head == "ros":
                    continue
                raise ValueError(
                    f"{where}unknown parameter {key!r} (groups: "
                    f"{', '.join(g + '.' for g in GROUPS)})"
                )
            groups[head][rest] = v
        try:
            task = TaskParams.from_dict(groups["task"])
            if task.map and path is not None and not Path(task.map).is_absolute():
                task = dataclasses.replace(task, map=str(Path(path).resolve().parent / task.map))
            t = Task(task)
            ld = dict(groups["learner"])
            kind = LearnerKind(ld.pop("kind", LearnerKind.kind)).kind
            for k in ("dim", "n_actions", "scale"):
                if k in ld:
                    raise ValueError(f"learner.{k} comes from the task; remove it")
            learner = LearnerConfig.from_dict(
                {**ld, "dim": t.dim, "n_actions": t.n_actions, "scale": t.scale}
            )
            run = build(RunParams, groups["run"], "parameter", "run.")
            grid = build(GridParams, groups["grid"], "parameter", "grid.")
            given = {k: v for k in groups["grid"] if (v := getattr(grid, k))}  # [] = not given
            for k, v in given.items():
                if len(v) != t.dim:
                    raise ValueError(f"grid.{k} must be a list of {t.dim} numbers, got {list(v)}")
            if lacks_grid(kind, given):
                raise ValueError(f"learner.kind {kind} needs grid.low, grid.high and grid.cell")
            tiles = build(TileParams, groups["tiles"], "parameter", "tiles.")
            if tiles.tile and len(tiles.tile) != t.dim:
                raise ValueError(f"tiles.tile must be a list of {t.dim} numbers")
        except (ValueError, TypeError) as e:
            raise ValueError(f"{where}{e}") from None
        return cls(
            path=path,
            task=task,
            learner=learner,
            learner_kind=kind,
            grid=given,
            tiles={k: getattr(tiles, k) for k in groups["tiles"] if getattr(tiles, k) != ()},
            trials=run.trials,
            max_steps=run.max_steps,
            merge_every=run.merge_every,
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

            t = {**dataclasses.asdict(TileParams()), **self.tiles}
            return TileSarsa(
                self.learner,
                self.grid["low"],
                self.grid["high"],
                t["tile"] or self.grid["cell"],
                n_tilings=int(t["n_tilings"]),
                traces=str(t["traces"]),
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
