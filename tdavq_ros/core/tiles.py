"""Tile coding with linear SARSA(lambda): the textbook peer for continuous states.

``n_tilings`` uniform grids over the box [low, high] (scaled units), each offset by
``k / n_tilings`` of a tile in every dimension (tiling k), one weight per (tile, action). The
value of (x, u) is the sum of the active tiles' weights; with ``alpha`` divided by the number of
tilings, as usual. SARSA(lambda) every step, with replacing (trace = 1 on the active features of
the taken action, others of the same features cleared) or accumulating traces (+1).

The same step API as the TD-AVQ learner (``start_trial``, ``step``, ``end_trial``,
``greedy_action``) so the runner drives it unchanged. ``n_cells`` reports the weights touched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import LearnerConfig
from .learner import explore
from .schema import check, setting

TRACE_CUTOFF = 1e-8


class TileCoder:
    """Active tile indices of a scaled state: one per tiling, offset tilings."""

    def __init__(self, low: np.ndarray, high: np.ndarray, tile: np.ndarray, n_tilings: int) -> None:
        self.low = np.asarray(low, dtype=float)
        self.high = np.asarray(high, dtype=float)
        self.tile = np.asarray(tile, dtype=float)
        if np.any(self.high <= self.low) or np.any(self.tile <= 0) or n_tilings < 1:
            raise ValueError("tile coder needs high > low, tile > 0 and n_tilings >= 1")
        self.n_tilings = int(n_tilings)
        # +1 tile per dimension: offsets shift a tiling by up to one tile
        self.shape = tuple(
            math.ceil((h - lo) / t) + 1 for lo, h, t in zip(self.low, self.high, self.tile)
        )
        self.per_tiling = int(np.prod(self.shape))
        self.n_features = self.per_tiling * self.n_tilings
        self._strides = np.array(
            [int(np.prod(self.shape[i + 1 :])) for i in range(len(self.shape))], dtype=np.int64
        )
        self._offsets = (np.arange(self.n_tilings)[:, None] / self.n_tilings) * self.tile
        self._hi = np.array(self.shape, dtype=np.int64) - 1
        self._base = np.arange(self.n_tilings, dtype=np.int64) * self.per_tiling

    def active(self, xs: np.ndarray) -> np.ndarray:
        """Feature indices (one per tiling) of scaled state xs."""
        idx = np.floor((xs - self.low + self._offsets) / self.tile).astype(np.int64)
        np.clip(idx, 0, self._hi, out=idx)
        return idx @ self._strides + self._base


@dataclass(frozen=True)
class TileParams:
    """The tile coder's settings (task files: ``tiles.*``)."""

    tile: tuple[float, ...] = setting((), "tile size per dimension, SI (empty: grid.cell)", gt=0.0)
    n_tilings: int = setting(8, "tilings, each offset by 1/n_tilings of a tile", ge=1)
    traces: str = setting(
        "replacing", "replacing (the taken action's trace set to 1) or accumulating (+1)",
        choices=("replacing", "accumulating"),
    )  # fmt: skip

    def __post_init__(self) -> None:
        check(self, "tiles.")


class TileSarsa:
    """Linear SARSA(lambda) over a tile coder; epsilon-greedy like the TD-AVQ learner."""

    kind = "tiles"

    def __init__(
        self,
        config: LearnerConfig,
        low: np.ndarray,
        high: np.ndarray,
        tile: np.ndarray,
        n_tilings: int = TileParams.n_tilings,
        traces: str = TileParams.traces,
        seed: int | None = None,
    ) -> None:
        TileParams(n_tilings=n_tilings, traces=traces)  # ValueError naming a bad one
        self.config = config
        self.rng = np.random.default_rng(seed)
        inv = 1.0 / np.asarray(config.scale, dtype=float)
        self._inv = inv
        self.coder = TileCoder(
            np.asarray(low) * inv, np.asarray(high) * inv, np.asarray(tile) * inv, n_tilings
        )
        self.traces = traces
        self.frozen = False  # evaluation: nothing learnt (TDLearner.frozen)
        n, a = self.coder.n_features, config.n_actions
        self.w = np.full((n, a), config.q_init / n_tilings)
        self.z = np.zeros((n, a))
        self._touched = np.zeros(n, dtype=bool)
        self.alpha = config.alpha / n_tilings
        self.trial = self.total_steps = self.trial_steps = 0
        self.epsilon = config.epsilon(0)
        self.in_trial = False
        self._f = np.zeros(0, dtype=np.int64)
        self._act = np.zeros(0, dtype=np.int64)  # features with non-zero traces
        self._act_set: set[int] = set()
        self._zs = 1.0  # true traces = z * _zs
        self._memo: dict[tuple, np.ndarray] = {}
        self.u_t = -1
        self.ez_u, self.ez_until = -1, 0
        if config.persistence != "cell":
            raise ValueError("tile coding decides on every step: persistence must stay 'cell'")

    @property
    def n_cells(self) -> int:
        """Weights touched (features visited x actions), the memory actually used."""
        return int(self._touched.sum()) * self.config.n_actions

    @property
    def eligibility(self) -> np.ndarray:
        """The traces z(feature, action), a copy."""
        return self.z * self._zs

    @property
    def n_weights(self) -> int:
        return self.w.size

    def _features(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        key = (x.shape, x.tobytes())
        f = self._memo.get(key)
        if f is not None:  # states repeat (a maze lives on a lattice): no recomputation
            return f
        if x.shape != (self.config.dim,) or not np.all(np.isfinite(x)):
            raise ValueError(f"state must be {self.config.dim} finite numbers, got {x}")
        if len(self._memo) > 100_000:
            self._memo.clear()
        f = self._memo[key] = self.coder.active(x * self._inv)
        return f

    def _q(self, f: np.ndarray) -> np.ndarray:
        return self.w[f].sum(axis=0)

    def _policy(self, f: np.ndarray) -> int:
        """epsilon-greedy (or ez-greedy: an exploratory action repeats, see TDLearner)."""
        u = explore(self, self.config.exploration == "ez")
        if u >= 0:
            return u
        q = self._q(f)
        best = np.flatnonzero(q == q.max())
        return int(best[0]) if len(best) == 1 else int(best[self.rng.integers(len(best))])

    def greedy_action(self, x: np.ndarray) -> int:
        return int(np.argmax(self._q(self._features(x))))

    def start_trial(self, x0: np.ndarray) -> int:
        self.end_trial()
        self._f = self._features(x0)
        self._touched[self._f] = True
        self.epsilon = self.config.epsilon(self.trial)
        self.ez_until = 0
        self.u_t = self._policy(self._f)
        self.trial_steps = 0
        self.in_trial = True
        return self.u_t

    def step(
        self, g: float, x_next: np.ndarray, terminal: bool = False, bumped: bool = False
    ) -> int:
        """SARSA(lambda): delta = g + gamma Q(x', u') - Q(x, u); w += alpha delta z.

        Traces live on the features that have them (``_act``), stored as ``z * _zs`` so the
        decay is one multiplication; every 32 steps a feature whose traces all fell below
        ``TRACE_CUTOFF`` (1e-8, a change below 1e-8 * alpha * delta) is dropped.
        """
        if not self.in_trial:
            raise RuntimeError("step() called outside a trial: call start_trial(x0) first")
        if not math.isfinite(g):
            raise ValueError(f"reward must be finite, got {g}")
        cfg = self.config
        f, u = self._f, self.u_t
        w, z = self.w, self.z
        q_sa = w[f, u].sum()
        if self.traces == "replacing":
            z[f, :] = 0.0
            z[f, u] = 1.0 / self._zs
        else:
            z[f, u] += 1.0 / self._zs
        new = [i for i in f.tolist() if i not in self._act_set]
        if new:
            self._act_set.update(new)
            self._act = np.fromiter(self._act_set, dtype=np.int64, count=len(self._act_set))
        act = self._act
        self.total_steps += 1
        self.trial_steps += 1
        alpha = 0.0 if self.frozen else self.alpha
        if terminal:
            w[act] += (alpha * (g - q_sa) * self._zs) * z[act]
            self.in_trial = False
            return -1
        f2 = self._features(x_next)
        self._touched[f2] = True
        u2 = self._policy(f2)
        delta = g + cfg.gamma * w[f2, u2].sum() - q_sa
        w[act] += (alpha * delta * self._zs) * z[act]
        self._zs *= cfg.gamma * cfg.lam
        if self._zs < 1e-100:  # renormalise the stored traces
            z[act] *= self._zs
            self._zs = 1.0
        if self.total_steps % 32 == 0:
            keep = np.abs(z[act]).max(axis=1) * self._zs >= TRACE_CUTOFF
            if not keep.all():
                z[act[~keep]] = 0.0
                self._act = act[keep]
                self._act_set = set(self._act.tolist())
        self._f, self.u_t = f2, u2
        return u2

    def relocate(self, x: np.ndarray, keep_traces: bool = False) -> int:
        """The state jumped to x without an action (``TDLearner.relocate``): no update, the
        traces cleared (``keep_traces``: kept); the action for x."""
        if not self.in_trial:
            raise RuntimeError("relocate() called outside a trial: call start_trial(x0) first")
        if not keep_traces:
            self.z[self._act] = 0.0
            self._act = np.zeros(0, dtype=np.int64)
            self._act_set = set()
            self._zs = 1.0
        self.ez_until = 0
        self._f = self._features(x)
        self._touched[self._f] = True
        self.u_t = self._policy(self._f)
        return self.u_t

    def end_trial(self) -> None:
        if self.u_t < 0 and not self.in_trial:
            return
        self.z[self._act] = 0.0
        self._act = np.zeros(0, dtype=np.int64)
        self._act_set = set()
        self._zs = 1.0
        self.trial += 1
        self.in_trial = False
        self.u_t = -1
        self.ez_until = 0
        self.epsilon = self.config.epsilon(self.trial)
