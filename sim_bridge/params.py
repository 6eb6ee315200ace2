"""World parameters: read from the ``tdavq_sim`` section of a task's ROS parameter file.

The files in ``config/`` are in ROS's own format (``node: ros__parameters: {...}``) so that the sim
node, the planner and the headless runner share one source of truth. ROS parameters cannot hold
nested lists, so rectangles are flat lists ``[x0, y0, x1, y1, x0, y0, ...]`` in world units.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tdavq_ros.training.run_config import read_params as read_section

SIM_NODE = "tdavq_sim"


def rects(flat: list[float], name: str) -> list[tuple[float, float, float, float]]:
    """Split a flat list into (x0, y0, x1, y1) rectangles, checking each one."""
    if len(flat) % 4:
        raise ValueError(f"{name} must hold groups of 4 numbers (x0, y0, x1, y1), got {len(flat)}")
    out = []
    for i in range(0, len(flat), 4):
        x0, y0, x1, y1 = (float(v) for v in flat[i : i + 4])
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"{name}[{i // 4}] = {[x0, y0, x1, y1]} must have x1 > x0 and y1 > y0")
        out.append((x0, y0, x1, y1))
    return out


@dataclass(frozen=True)
class WorldParams:
    """Every parameter of the worlds, with defaults; ``from_dict`` refuses unknown keys."""

    world: str = "open_maze"  # open_maze | critical_maze | peg_in_hole
    unit: float = 0.1  # metres per world unit
    max_steps: int = 1000  # truncation
    # mazes
    size: tuple[float, ...] = (12.0, 10.0)
    walls: tuple[float, ...] = ()
    goal: tuple[float, ...] = (10.0, 8.0, 12.0, 10.0)
    start: tuple[float, ...] = (0.0, 0.0, 12.0, 10.0)
    barrier_y: float = -1.0  # < 0: no barrier
    barrier_thickness: float = 1.0
    opening: tuple[float, ...] = ()  # (x0, x1) of the barrier's opening
    robot_radius: float = 0.25
    step: float = 1.0  # units per action
    n_beams: int = 16
    beam_range: float = 10.0  # units
    # peg-in-hole
    workspace: tuple[float, ...] = (64.0, 30.0)
    peg_size: tuple[float, ...] = (4.0, 8.0)  # width, length
    hole_width: float = 4.0
    clearance: float = 0.2
    hole_x: float = 32.0
    hole_depth: float = 8.0
    hole_chamfer: float = 1.0
    insert_depth: float = 4.0
    peg_start: tuple[float, ...] = (2.0, 2.0, 62.0, 22.0)  # region of the peg tip at reset
    max_force: float = 20.0  # N: the arm's push when blocked (sets the peg's effective mass)
    friction: float = 0.1
    dt: float = 0.01  # s per physics step (one per action)
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.extra:
            raise ValueError(f"unknown world parameter(s): {', '.join(sorted(self.extra))}")
        if self.world not in ("open_maze", "critical_maze", "peg_in_hole"):
            raise ValueError(
                f"world must be open_maze, critical_maze or peg_in_hole, got {self.world!r}"
            )
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v}")
        for name in (
            "unit",
            "step",
            "beam_range",
            "max_force",
            "dt",
            "hole_width",
            "hole_depth",
            "insert_depth",
            "barrier_thickness",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("clearance", "hole_chamfer", "friction", "robot_radius"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.max_steps < 1 or self.n_beams < 0:
            raise ValueError("max_steps must be >= 1 and n_beams >= 0")
        for name, n in (("size", 2), ("workspace", 2), ("peg_size", 2)):
            if len(getattr(self, name)) != n or min(getattr(self, name)) <= 0:
                raise ValueError(f"{name} must be {n} positive numbers, got {getattr(self, name)}")

    def to_dict(self) -> dict[str, Any]:
        """Every field by name (what ``from_dict`` takes back)."""
        return {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WorldParams:
        known = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k not in known:
                continue
            ftype = next(f.type for f in dataclasses.fields(cls) if f.name == k)
            if "tuple" in str(ftype):
                if not isinstance(v, (list, tuple)):
                    raise ValueError(f"{k} must be a list of numbers, got {v!r}")
                kw[k] = tuple(_num(k, x) for x in v)
            elif ftype in ("float", float):
                kw[k] = _num(k, v)
            elif ftype in ("int", int):
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ValueError(f"{k} must be an integer, got {v!r}")
                kw[k] = v
            else:
                if not isinstance(v, str):
                    raise ValueError(f"{k} must be a string, got {v!r}")
                kw[k] = v
        extra = {k: v for k, v in d.items() if k not in known}
        return cls(**kw, extra=extra)

    @classmethod
    def from_file(cls, path: str | Path) -> WorldParams:
        try:
            return cls.from_dict(read_section(path, SIM_NODE))
        except ValueError as e:
            if str(path) in str(e):
                raise
            raise ValueError(f"{path}: {e}") from None


def _num(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{name} must be a number, got {v!r}")
    return float(v)
