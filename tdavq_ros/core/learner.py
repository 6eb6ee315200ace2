"""The TD(lambda) machinery of the paper's Fig. 3, driven one step at a time (TDAVQ and GridLearner
subclass it with their quantizers: tdavq.py, grid.py).

Read beside Fig. 3. A trial is::

    u = agent.start_trial(x0)                  # "Initialize x_t, u_t"
    while not done:
        g, x1, terminal, bumped = world(u)     # "execute action u_t, observe g and x_{t+1}"
        u = agent.step(g, x1, terminal=terminal, bumped=bumped)
    agent.end_trial()                          # after a terminal step or at the step limit
    agent.merge()                              # between trials (Fig. 3, second box)

The same object serves a headless loop and the ROS planner (one ``step`` per control tick).

Implementation notes that change nothing in the algorithm:
- The trace ``zeta`` is stored as ``_z * _zs``: the decay "zeta := gamma*lambda*zeta for all c, u"
  is one multiplication of the scalar ``_zs``; ``Q += alpha*tau*zeta`` still touches every pair.
- u_{t+1} is drawn only when it is used (Fig. 3 draws it every step, then discards it when the
  action is held); the distribution of every used action is the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .config import LearnerConfig

_RENORM = 1e-100  # rescale the stored traces when their common factor falls below this
SPARSE_FACTOR = 8  # update only the visited rows while they are under 1/SPARSE_FACTOR of all
SPARSE_MIN_PAIRS = 16384  # ... and only in tables this big (smaller: the dense pass is cheaper)


def ez_duration(rng: np.random.Generator, config: LearnerConfig) -> int:
    """ez-greedy's repeat length: n >= 1 with p(n) proportional to n^-ez_mu, capped at ez_max."""
    return min(int(rng.zipf(config.ez_mu)), config.ez_max)


def explore(agent: Any, ez: bool) -> int:
    """The exploring half of (ez-)epsilon-greedy, shared by every learner: the repeated action
    while an ez run lasts (``total_steps < ez_until``), else with probability epsilon a uniform
    action (with ez-greedy it starts a run of ``ez_duration`` steps); -1: act greedily."""
    if ez and agent.total_steps < agent.ez_until:
        return agent.ez_u
    if agent.epsilon > 0.0 and agent.rng.random() < agent.epsilon:
        u = int(agent.rng.integers(agent.config.n_actions))
        if ez:
            agent.ez_u = u
            agent.ez_until = agent.total_steps + ez_duration(agent.rng, agent.config)
        return u
    return -1


class TDLearner:
    """The TD(lambda) machinery of Fig. 3 over some quantizer (codebook or grid)."""

    kind = "base"

    def __init__(self, config: LearnerConfig, seed: int | None = None) -> None:
        self.config = config
        self.rng = np.random.default_rng(seed)
        self._inv_scale = 1.0 / np.asarray(config.scale, dtype=float)
        self._inv_list = self._inv_scale.tolist()
        self._limit = config.state_limit
        self._gl = config.gamma * config.lam
        cap = max(self._n_cells(), 1)
        self._q = np.full((cap, config.n_actions), config.q_init)
        self._z = np.zeros((cap, config.n_actions))
        self._zs = 1.0
        self._row_set: set[int] = set()  # rows with non-zero traces (see _td)
        self._row_idx: np.ndarray | None = None
        self._visits = np.zeros(cap, dtype=np.int64)
        self._tmp = np.zeros((cap, config.n_actions))
        # per-trial state of Fig. 3
        self.c_t = -1  # current codeword (cell) index
        self.u_t = -1  # current action
        self.acc_reward = 0.0
        self.acc_discounted = 0.0  # sum of gamma^k g over the steps since acc_reward's reset
        self.disc_pow = 1.0  # gamma^k for the next of those steps
        self.in_trial = False
        # ez-greedy: the exploratory action repeats while total_steps < ez_until
        self.ez_u = -1
        self.ez_until = 0
        self._ez = config.exploration == "ez"
        self._hold = config.persistence == "cell"
        # counters
        self.trial = 0  # trials completed
        self.total_steps = 0
        self.trial_steps = 0
        self.td_updates = 0
        self.appends = 0
        self.merges = 0
        self.epsilon = config.epsilon(0)

    # -- quantizer hooks (overridden) ----------------------------------------------------------
    def _n_cells(self) -> int:
        raise NotImplementedError

    def _quantize(self, xs: list[float], hint: int) -> int:
        raise NotImplementedError

    def _try_append(self, xs: list[float]) -> int:
        """Fig. 3's append test inside one cell; returns the new index or -1."""
        return -1

    def _on_first_state(self, xs: list[float]) -> None:
        """Called by the first start_trial (TD-AVQ puts c_1 at the initial state)."""

    # -- public API ----------------------------------------------------------------------------
    @property
    def n_cells(self) -> int:
        return self._n_cells()

    @property
    def q(self) -> np.ndarray:
        """Action values Q(c, u), shape (cells, actions), read-only view."""
        v = self._q[: self._n_cells()]
        v.flags.writeable = False
        return v

    @property
    def eligibility(self) -> np.ndarray:
        """Eligibility traces zeta(c, u), shape (cells, actions), a copy."""
        return self._z[: self._n_cells()] * self._zs

    @property
    def visits(self) -> np.ndarray:
        """How many times each cell was entered (trial starts and cell changes)."""
        return self._visits[: self._n_cells()].copy()

    def scale_state(self, x: np.ndarray | list[float]) -> np.ndarray:
        """Validate a state in its own units and return it scaled (a new array)."""
        return np.array(self._scaled(x))

    def _scaled(self, x: np.ndarray | list[float]) -> list[float]:
        """Validate and scale a state; a Python list (cheaper than numpy at these sizes)."""
        if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 1:
            xl = x.tolist()
        else:
            try:
                arr = np.asarray(x, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"state must be a vector of numbers, got {x!r}") from None
            if arr.ndim != 1:
                raise ValueError(f"state must have shape ({self.config.dim},), got {arr.shape}")
            xl = arr.tolist()
        if len(xl) != self.config.dim:
            raise ValueError(f"state must have shape ({self.config.dim},), got ({len(xl)},)")
        # one sum catches NaN/inf; a finite sum may still overflow, then check each value
        if not math.isfinite(sum(xl)) and not all(map(math.isfinite, xl)):
            raise ValueError(f"state must be finite, got {xl}")
        xs = [v * s for v, s in zip(xl, self._inv_list)]
        if max(xs) > self._limit or min(xs) < -self._limit:
            bad = next(i for i, v in enumerate(xs) if abs(v) > self._limit)
            raise ValueError(
                f"state component {bad} = {xl[bad]!r} is out of range: |x / scale| must be <= "
                f"state_limit = {self.config.state_limit:g}"
            )
        return xs

    def cell_of(self, x: np.ndarray | list[float]) -> int:
        """The cell a state (own units) falls in; no learning."""
        return self._quantize(self._scaled(x), -1)

    def greedy_action(self, x: np.ndarray | list[float]) -> int:
        """The highest-valued action in x's cell (ties: lowest index); no learning, no RNG."""
        c = self.cell_of(x)
        return int(np.argmax(self._q[c])) if c >= 0 else 0

    def start_trial(self, x0: np.ndarray | list[float]) -> int:
        """Begin a trial at state x0; returns the first action u_t."""
        xs = self._scaled(x0)
        self.end_trial()  # a trial left open (e.g. cut short) is closed first
        if self._n_cells() == 0:
            self._on_first_state(xs)
        self.epsilon = self.config.epsilon(self.trial)
        self.c_t = self._quantize(xs, -1)
        self.ez_until = 0
        self.u_t = self._policy(self.c_t)
        self._reset_acc()
        self.trial_steps = 0
        self.in_trial = True
        self._visits[self.c_t] += 1
        return self.u_t

    def step(
        self,
        g: float,
        x_next: np.ndarray | list[float],
        terminal: bool = False,
        bumped: bool = False,
    ) -> int:
        """One pass of Fig. 3's loop: reward g and state x_{t+1} observed after u_t.

        Returns u_{t+1} (or -1 after a terminal step, which also ends the trial's learning).
        """
        if not self.in_trial:
            raise RuntimeError("step() called outside a trial: call start_trial(x0) first")
        g = float(g)
        if not math.isfinite(g):
            raise ValueError(f"reward must be finite, got {g}")
        xs = self._scaled(x_next)
        cfg = self.config
        self.total_steps += 1
        self.trial_steps += 1
        c_t, u_t = self.c_t, self.u_t
        c_next = self._quantize(xs, c_t)

        if terminal and cfg.terminal_rule == "td":
            # the goal's reward is never lost: a TD update with the terminal target (no
            # bootstrap), after the same-cell append test so the partition still refines there
            self._accumulate(g)
            if c_next == c_t:
                self._try_append(xs)
            r = self.acc_reward if cfg.td_reward == "accumulated" else g
            self._td(r - self._q[c_t, u_t], c_t, u_t)
            self._reset_acc()
            self.in_trial = False
            return -1

        if c_next == c_t:
            self._accumulate(g)
            new = self._try_append(xs)
            if new >= 0:
                # u_{t+1} was drawn for c_{t+1} = c_t before c_{t+1} := c_new
                u_next = self._policy(c_t)
                self._reset_acc()
                c_next = new
            elif bumped and cfg.bump_rule == "redraw":
                u_next = self._policy(c_t)
            elif bumped and cfg.bump_rule == "self_td":
                u_next = self._policy(c_t)
                r = self.acc_reward if cfg.td_reward == "accumulated" else g
                self._td(r + cfg.gamma * self._q[c_t, u_next] - self._q[c_t, u_t], c_t, u_t)
                self._reset_acc()
            elif self._hold:
                u_next = u_t
            else:  # persistence "none" (ablation): re-decide on every step inside the cell
                u_next = self._policy(c_t)
        else:
            u_next = self._policy(c_next)
            r = self.acc_reward + g if cfg.td_reward == "accumulated" else g
            self._td(r + cfg.gamma * self._q[c_next, u_next] - self._q[c_t, u_t], c_t, u_t)
            self._reset_acc()

        if c_next != c_t:
            self._visits[c_next] += 1
        self.c_t, self.u_t = c_next, u_next
        if terminal:
            self.in_trial = False
            return -1
        return u_next

    def set_action(self, u: int) -> None:
        """Override the action to be executed next (e.g. a safety layer or a demonstration)."""
        self.u_t = self._check_action(u)

    def end_trial(self) -> None:
        """Close the trial (after a terminal step or at the step limit): traces, counters.

        A trial cut by the step limit gets no update (there is no x_{t+1} to learn from).
        Calling it again, or with no trial started, does nothing.
        """
        if self.c_t < 0:
            return
        if self.config.trace_reset == "trial":
            self._clear_traces()
        self.trial += 1
        self.in_trial = False
        self.c_t = -1
        self.u_t = -1
        self._reset_acc()
        self.ez_until = 0
        self.epsilon = self.config.epsilon(self.trial)

    # -- internals -----------------------------------------------------------------------------
    def _check_action(self, u: int) -> int:
        if isinstance(u, bool) or not isinstance(u, (int, np.integer)):
            raise ValueError(f"action must be an integer, got {u!r}")
        if not 0 <= int(u) < self.config.n_actions:
            raise ValueError(f"action {u} out of range [0, {self.config.n_actions})")
        return int(u)

    def _reset_acc(self) -> None:
        self.acc_reward = 0.0
        self.acc_discounted = 0.0
        self.disc_pow = 1.0

    def _accumulate(self, g: float) -> None:
        self.acc_reward += g
        self.acc_discounted += self.disc_pow * g
        self.disc_pow *= self.config.gamma

    def _policy(self, c: int) -> int:
        """epsilon-greedy on Q(c, .); with ez-greedy, an exploratory action repeats."""
        u = explore(self, self._ez)
        if u >= 0:
            return u
        row = self._q[c].tolist()
        best = max(row)
        if self.config.tie_break == "first":
            return row.index(best)
        ties = [i for i, v in enumerate(row) if v == best]
        return ties[0] if len(ties) == 1 else ties[int(self.rng.integers(len(ties)))]

    def _td(self, tau: float, c: int, u: int) -> None:
        """zeta(c_t,u_t) += 1; Q += alpha*tau*zeta for all pairs; zeta *= gamma*lambda.

        Only pairs with a non-zero trace can change, and those lie in the rows visited since the
        traces were cleared (``_row_set``). A pass over every pair is the cheaper way while the
        table is small (2-4 us up to 1500 x 4; indexing the visited rows costs 5+ us); in a big
        table (>= SPARSE_MIN_PAIRS pairs) whose visited rows are under 1/8 of it (a 19 456-state
        grid: 240 us dense) only they are touched. Same arithmetic on every non-zero pair.
        """
        m = self._n_cells()
        if c not in self._row_set:
            self._row_set.add(c)
            self._row_idx = None
        self._z[c, u] += 1.0 / self._zs
        k = self.config.alpha * tau * self._zs
        if k != 0.0:
            if self._sparse_ok(m):
                if self._row_idx is None:
                    self._row_idx = np.fromiter(self._row_set, dtype=np.intp)
                rows = self._row_idx
                self._q[rows] += self._z[rows] * k
            else:
                t = self._tmp[:m]
                np.multiply(self._z[:m], k, out=t)
                self._q[:m] += t
        self._zs *= self._gl
        if self._zs < _RENORM:
            self._z[:m] *= self._zs
            self._zs = 1.0
        self.td_updates += 1

    def _sparse_ok(self, m: int) -> bool:
        """Touch only the visited rows? Worth it for big tables with few visited rows."""
        return (
            m * self.config.n_actions >= SPARSE_MIN_PAIRS and SPARSE_FACTOR * len(self._row_set) < m
        )

    def _clear_traces(self) -> None:
        m = self._n_cells()
        if self._sparse_ok(m):
            if self._row_set:
                self._z[np.fromiter(self._row_set, dtype=np.intp)] = 0.0
        else:
            self._z[:m] = 0.0
        self._zs = 1.0
        self._row_set = set()
        self._row_idx = None

    def _reindex_traces(self) -> None:
        """The rows holding non-zero traces (after a merge or a load)."""
        z = self._z[: self._n_cells()]
        self._row_set = set(np.flatnonzero(np.any(z != 0.0, axis=1)).tolist())
        self._row_idx = None

    def _resize(self, cap: int) -> None:
        for name, fill in (("_q", self.config.q_init), ("_z", 0.0), ("_tmp", 0.0)):
            old = getattr(self, name)
            new = np.full((cap, old.shape[1]), fill)
            new[: len(old)] = old
            setattr(self, name, new)
        v = np.zeros(cap, dtype=np.int64)
        v[: len(self._visits)] = self._visits
        self._visits = v
