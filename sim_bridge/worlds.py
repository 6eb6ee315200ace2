"""The paper's simulated worlds on PyBullet (DIRECT mode), as Gymnasium environments.

- ``MazeWorld`` plays the mobile robot of Section 4: state (x, y), four compass actions of one
  unit each, 16 range beams over 360 degrees, walls from configuration. The open maze (Fig. 5)
  and the critical-region maze (Fig. 6, a barrier with a narrow opening) are two configurations.
- ``PegInHoleWorld`` plays the 2-D peg of Section 5: eight directions at constant speed, contact
  force/torque from PyBullet's contact points, insertion depth.

The worlds know nothing of TD-AVQ: ``step`` returns reward 0.0 and ``terminated=False``; the facts a
task needs (goal, bump, contact, inserted) are in ``info``; ``truncated`` is set at ``max_steps``.
Geometry is in world units; observations are SI (``unit`` metres per world unit).
"""

from __future__ import annotations

from typing import Any

from .base import BulletWorld, with_overrides
from .map_world import MapWorld
from .maze import COMPASS, COMPASS_NAMES, MazeWorld
from .params import WorldParams
from .peg import PEG_CROWN, PegInHoleWorld

__all__ = [
    "COMPASS",
    "COMPASS_NAMES",
    "PEG_CROWN",
    "BulletWorld",
    "MapWorld",
    "MazeWorld",
    "PegInHoleWorld",
    "from_param_file",
    "make_world",
]


def make_world(params: WorldParams, render_mode: str | None = None) -> BulletWorld:
    """The world a parameter set describes."""
    if params.world == "peg_in_hole":
        return PegInHoleWorld(params, render_mode)
    if params.world == "map":
        return MapWorld(params, render_mode)
    return MazeWorld(params, render_mode)


def from_param_file(path: str, render_mode: str | None = None, **overrides: Any) -> BulletWorld:
    """The world of a task file's ``tdavq_sim`` section, with overrides (the runner's hook)."""
    p = WorldParams.from_file(path)
    return make_world(with_overrides(p, overrides), render_mode)
