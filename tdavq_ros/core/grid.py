"""The uniform-grid control: the same TD rule of Fig. 3 over fixed cells (no append, no merge)."""

from __future__ import annotations

import numpy as np

from .config import LearnerConfig
from .learner import TDLearner
from .quantizer import UniformGrid


class GridLearner(TDLearner):
    """The uniform-grid control: the same TD rule of Fig. 3 over fixed cells (no append/merge)."""

    kind = "grid"

    def __init__(
        self,
        config: LearnerConfig,
        low: np.ndarray | list[float],
        high: np.ndarray | list[float],
        cell: np.ndarray | list[float],
        seed: int | None = None,
    ) -> None:
        """low/high/cell in the state's own units (scaled internally like the codebook)."""
        inv = 1.0 / np.asarray(config.scale, dtype=float)
        low, high, cell = (np.asarray(v, dtype=float) for v in (low, high, cell))
        if low.shape != (config.dim,):
            raise ValueError(f"grid low must have {config.dim} entries, got {low.shape}")
        self.grid = UniformGrid(low * inv, high * inv, cell * inv)
        self.grid_spec = (low, high, cell)
        super().__init__(config, seed)

    def _n_cells(self) -> int:
        return self.grid.m

    def _quantize(self, xs: list[float], hint: int) -> int:
        return self.grid.nearest(xs, hint)

    @property
    def codewords(self) -> np.ndarray:
        """Cell centres in the state's own units."""
        return self.grid.centres() * np.asarray(self.config.scale)
