"""What every world shares: a private PyBullet client in DIRECT mode, action checks, overrides."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pybullet as pb

from .params import WorldParams


class BulletWorld(gym.Env):
    """A private PyBullet client in DIRECT mode, closed with the env."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, params: WorldParams, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.params = params
        self.render_mode = render_mode
        self.unit = params.unit
        self._cid = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, 0, physicsClientId=self._cid)
        self.steps = 0

    def _box(self, x0: float, y0: float, x1: float, y1: float, z: float = 1.0) -> int:
        shape = pb.createCollisionShape(
            pb.GEOM_BOX,
            halfExtents=[(x1 - x0) / 2, (y1 - y0) / 2, z / 2],
            physicsClientId=self._cid,
        )
        return pb.createMultiBody(
            0, shape, -1, [(x0 + x1) / 2, (y0 + y1) / 2, 0.0], physicsClientId=self._cid
        )

    def _check_action(self, action: Any) -> int:
        if type(action) is int and 0 <= action < self._n_actions:
            return action
        n = self.action_space.n
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise ValueError(f"action must be an integer in [0, {n}), got {action!r}")
        if not 0 <= int(action) < n:
            raise ValueError(f"action {action} out of range [0, {n})")
        return int(action)

    def close(self) -> None:
        if self._cid is not None and self._cid >= 0:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = -1

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def with_overrides(params: WorldParams, overrides: dict[str, Any]) -> WorldParams:
    """``params`` with some fields replaced (validated again)."""
    if not overrides:
        return params
    return WorldParams.from_dict({**params.to_dict(), **overrides})
