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
- The trace ``zeta`` is stored as ``_wz * _zs``: the decay "zeta := gamma*lambda*zeta for all c, u"
  is one multiplication of the scalar ``_zs``.
- Only pairs with a non-zero trace change in ``Q += alpha*tau*zeta``, and those lie in the rows
  entered since the traces were last cleared: the *working set*. Its rows' Q values and traces
  live in compact arrays (``_wq``, ``_wz``, slot order = order of first entry), so the update is
  one contiguous pass over them however big the table is; the full table ``_q`` is brought up
  to date (``_sync``) whenever it is read as a whole and when the traces are cleared. Each Q value
  gets the same ``q + z*k`` as in a pass over every pair: the results are bit-identical.
- u_{t+1} is drawn only when it is used (Fig. 3 draws it every step, then discards it when the
  action is held); the distribution of every used action is the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .config import LearnerConfig

_RENORM = 1e-100  # rescale the stored traces when their common factor falls below this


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
        self._visits = np.zeros(cap, dtype=np.int64)
        # the working set (module notes): slot s holds row _wrows[s]; _wq/_wz its Q and traces
        self._zs = 1.0
        self._wslot: dict[int, int] = {}
        self._wrows: list[int] = []
        self._widx: np.ndarray | None = None  # _wrows as an index array, built when needed
        self._wq = np.zeros((16, config.n_actions))
        self._wz = np.zeros_like(self._wq)
        self._wt = np.zeros_like(self._wq)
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
        #: evaluation (beyond Fig. 3): nothing is learnt, no TD update changes Q and no cell is
        #: added; the rest of a step (cells, actions, counters) as ever
        self.frozen = False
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
        self._sync()
        v = self._q[: self._n_cells()]
        v.flags.writeable = False
        return v

    @property
    def eligibility(self) -> np.ndarray:
        """Eligibility traces zeta(c, u), shape (cells, actions), a copy."""
        z = np.zeros((self._n_cells(), self.config.n_actions))
        n = len(self._wrows)
        if n:
            z[self._rows_index()] = self._wz[:n] * self._zs
        return z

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
        return int(np.argmax(self._qrow(c))) if c >= 0 else 0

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
            self._td(r - self._qrow(c_t)[u_t], c_t, u_t)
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
                row = self._qrow(c_t)
                self._td(r + cfg.gamma * row[u_next] - row[u_t], c_t, u_t)
                self._reset_acc()
            elif self._hold:
                u_next = u_t
            else:  # persistence "none" (ablation): re-decide on every step inside the cell
                u_next = self._policy(c_t)
        else:
            u_next = self._policy(c_next)
            r = self.acc_reward + g if cfg.td_reward == "accumulated" else g
            self._td(r + cfg.gamma * self._qrow(c_next)[u_next] - self._qrow(c_t)[u_t], c_t, u_t)
            self._reset_acc()

        if c_next != c_t:
            self._visits[c_next] += 1
        self.c_t, self.u_t = c_next, u_next
        if terminal:
            self.in_trial = False
            return -1
        return u_next

    def relocate(self, x: np.ndarray | list[float], keep_traces: bool = False) -> int:
        """The state jumped to x without an action (a robot's localiser corrected its pose):
        the trial goes on from x, and nothing is learnt from the jump, since there is no
        transition to learn from. The traces are cleared (the chain of transitions broke
        there; ``keep_traces``: kept, since the robot's own path went on unbroken and only its
        estimate jumped, so the cells before the jump still share the credit of what follows)
        and the reward gathered inside the old cell is dropped; x's cell is entered. Returns
        the action for x. Beyond Fig. 3: a robot's event, not part of the algorithm."""
        if not self.in_trial:
            raise RuntimeError("relocate() called outside a trial: call start_trial(x0) first")
        xs = self._scaled(x)
        if not keep_traces:
            self._clear_traces()
        self._reset_acc()
        self.ez_until = 0
        self.c_t = self._quantize(xs, self.c_t)
        self._visits[self.c_t] += 1
        self.u_t = self._policy(self.c_t)
        return self.u_t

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
        row = self._qrow(c).tolist()
        best = max(row)
        if self.config.tie_break == "first":
            return row.index(best)
        ties = [i for i, v in enumerate(row) if v == best]
        return ties[0] if len(ties) == 1 else ties[int(self.rng.integers(len(ties)))]

    def _qrow(self, c: int) -> np.ndarray:
        """Q(c, .) as it is now (the working set's copy for its rows), a view."""
        s = self._wslot.get(c)
        return self._q[c] if s is None else self._wq[s]

    def _rows_index(self) -> np.ndarray:
        if self._widx is None:
            self._widx = np.array(self._wrows, dtype=np.intp)
        return self._widx

    def _sync(self) -> None:
        """Write the working set's Q values into the full table."""
        if self._wrows:
            self._q[self._rows_index()] = self._wq[: len(self._wrows)]

    def _enter(self, c: int) -> int:
        """Add row c to the working set (its traces are zero); returns its slot."""
        s = len(self._wrows)
        if s == len(self._wq):
            for name in ("_wq", "_wz", "_wt"):
                old = getattr(self, name)
                new = np.zeros((2 * s, old.shape[1]))
                new[:s] = old
                setattr(self, name, new)
        self._wq[s] = self._q[c]
        self._wz[s] = 0.0
        self._wslot[c] = s
        self._wrows.append(c)
        self._widx = None
        return s

    def _td(self, tau: float, c: int, u: int) -> None:
        """zeta(c_t,u_t) += 1; Q += alpha*tau*zeta for all pairs; zeta *= gamma*lambda.

        The pass runs over the working set only (module notes): every pair outside it has a
        zero trace, so its Q value could not change. Same arithmetic on every non-zero pair.
        """
        s = self._wslot.get(c)
        if s is None:
            s = self._enter(c)
        self._wz[s, u] += 1.0 / self._zs
        n = len(self._wrows)
        k = 0.0 if self.frozen else self.config.alpha * tau * self._zs
        if k != 0.0:
            t = self._wt[:n]
            np.multiply(self._wz[:n], k, out=t)
            self._wq[:n] += t
        self._zs *= self._gl
        if self._zs < _RENORM:
            self._wz[:n] *= self._zs
            self._zs = 1.0
        self.td_updates += 1

    def _clear_traces(self) -> None:
        self._sync()
        self._zs = 1.0
        self._wslot = {}
        self._wrows = []
        self._widx = None

    def _set_tables(self, q: np.ndarray, z: np.ndarray) -> None:
        """Replace Q and the true traces of the first len(q) rows (a merge or a load); the
        working set becomes the rows holding non-zero traces."""
        m = len(q)
        self._clear_traces()
        self._q[:m] = q
        for c in np.flatnonzero(np.any(z != 0.0, axis=1)).tolist():
            self._wz[self._enter(c)] = z[c]

    def _resize(self, cap: int) -> None:
        new = np.full((cap, self._q.shape[1]), self.config.q_init)
        new[: len(self._q)] = self._q
        self._q = new
        v = np.zeros(cap, dtype=np.int64)
        v[: len(self._visits)] = self._visits
        self._visits = v
