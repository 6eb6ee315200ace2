"""TD-AVQ: Fig. 3 with the adaptive codebook (append inside a cell, merge between trials)."""

from __future__ import annotations

import numpy as np

from .config import LearnerConfig
from .learner import TDLearner
from .merge import merge_pass
from .quantizer import Codebook


class TDAVQ(TDLearner):
    """TD-AVQ: Fig. 3 with the adaptive codebook (append inside a cell, merge between trials)."""

    kind = "tdavq"

    def __init__(self, config: LearnerConfig, seed: int | None = None) -> None:
        self.codebook = Codebook(config.dim)
        super().__init__(config, seed)
        self._delta2 = config.delta**2

    @classmethod
    def from_arrays(
        cls,
        config: LearnerConfig,
        codewords: np.ndarray,
        q: np.ndarray,
        seed: int | None = None,
    ) -> TDAVQ:
        """A learner with the given codewords (state's own units) and Q, between trials."""
        cw = np.asarray(codewords, dtype=float)
        q = np.asarray(q, dtype=float)
        if cw.ndim != 2 or cw.shape[1] != config.dim:
            raise ValueError(f"codewords must have shape (m, {config.dim}), got {cw.shape}")
        if q.shape != (len(cw), config.n_actions):
            raise ValueError(f"q must have shape ({len(cw)}, {config.n_actions}), got {q.shape}")
        if not (np.all(np.isfinite(cw)) and np.all(np.isfinite(q))):
            raise ValueError("codewords and q must be finite")
        agent = cls(config, seed)
        agent._load_cells(cw / np.asarray(config.scale), q)
        return agent

    def _load_cells(self, cw_scaled: np.ndarray, q: np.ndarray) -> None:
        m = len(cw_scaled)
        self.codebook.replace_all(cw_scaled)
        if m > self._q.shape[0]:
            self._resize(m)
        self._visits[:m] = 0
        self._set_tables(q, np.zeros_like(q))

    def _n_cells(self) -> int:
        return self.codebook.m

    def _quantize(self, xs: list[float], hint: int) -> int:
        return self.codebook.nearest(xs, hint)

    def _on_first_state(self, xs: list[float]) -> None:
        self._append(xs, parent=-1)

    @property
    def codewords(self) -> np.ndarray:
        """Codewords in the state's own units, shape (cells, dim)."""
        return self.codebook.codewords / self._inv_scale

    def _try_append(self, xs: list[float]) -> int:
        if self.frozen:  # evaluation: the partition stays as it is
            return -1
        cfg = self.config
        if cfg.chi_signal == "accumulated":
            acc = self.acc_reward
        elif cfg.chi_signal == "discounted":
            acc = self.acc_discounted
        else:  # td_error: as if x_{t+1} began a new cell holding c_t's values
            row = self._qrow(self.c_t)
            acc = self.acc_reward + cfg.gamma * float(row.max()) - float(row[self.u_t])
        if not (acc > cfg.chi if cfg.chi_test == "signed" else abs(acc) > cfg.chi):
            return -1
        d2 = self.codebook.dist2(self.c_t, xs)
        if not (d2 > self._delta2 if cfg.delta_test == "strict" else d2 >= self._delta2):
            return -1
        return self._append(xs, parent=self.c_t)

    def _append(self, xs: list[float], parent: int) -> int:
        if self.codebook.m == self._q.shape[0]:
            self._resize(2 * self._q.shape[0])
        k = self.codebook.append(xs)
        self._q[k] = (
            self._qrow(parent)
            if parent >= 0 and self.config.new_q == "parent"
            else self.config.q_init
        )
        self._visits[k] = 0
        self.appends += 1
        return k

    def merge(self) -> tuple[int, int]:
        """Fig. 3's second box: merge nearest-neighbour pairs with similar Q profiles.

        Between trials only. Returns (cells before, cells after).
        """
        if self.c_t >= 0:
            raise RuntimeError("merge() during a trial: merge between trials (end_trial first)")
        before = self.codebook.m
        if before < 2:
            return before, before
        cw = self.codebook.codewords.copy()
        m = before
        q = self.q.copy()
        z = self.eligibility
        visits = self._visits[:m].copy()
        if self.config.merge_order == "snapshot":
            cw, q, z, visits = merge_pass(cw, q, z, visits, self.config, once=True)
        else:
            while True:
                n = len(cw)
                cw, q, z, visits = merge_pass(cw, q, z, visits, self.config, once=False)
                if len(cw) == n:
                    break
        after = len(cw)
        self.codebook.replace_all(cw)
        cap = max(self._q.shape[0], after)
        self._clear_traces()
        self._q = np.full((cap, self.config.n_actions), self.config.q_init)
        self._visits = np.zeros(cap, dtype=np.int64)
        self._visits[:after] = visits
        self._set_tables(q, z)
        self.merges += before - after
        return before, after
