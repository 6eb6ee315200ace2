"""Learner configuration: every parameter of Fig. 3 and every reading of an ambiguity, named.

The paper gives no values for chi, delta, rho, alpha, gamma, lambda or the epsilon schedule; the
defaults here are placeholders chosen for the package's tasks (see the README, "Parameters"). Each
``*_rule``/``*_test``/``merge_*`` option names one reading of a place where Fig. 3 is ambiguous;
``FAITHFUL`` collects the most literal reading of every one of them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

#: The choices each categorical option accepts (first = most literal reading of Fig. 3).
CHOICES: dict[str, tuple[str, ...]] = {
    # "accReward exceeds chi": signed (acc > chi, never true for penalties) or |acc| > chi.
    "chi_test": ("signed", "magnitude"),
    # Reward in the TD error after steps inside one cell: the last g only, or acc_reward + g.
    "td_reward": ("last", "accumulated"),
    # Trial end: literal (the terminal step is an ordinary step: a goal inside the current cell
    # only feeds acc_reward) or td (always a TD update with the terminal target, no bootstrap).
    "terminal_rule": ("literal", "td"),
    # Minimum resolution: ||c_t - x_{t+1}|| > delta (strict, as written) or >= delta.
    "delta_test": ("strict", "inclusive"),
    # A bump inside one's own cell with no append: hold the action (literal), redraw it
    # epsilon-greedily, or make a TD self-transition that carries the penalty.
    "bump_rule": ("hold", "redraw", "self_td"),
    # Q of an appended codeword: q_init for every action, or a copy of the parent cell's profile.
    "new_q": ("init", "parent"),
    # Merge similarity: sum over actions of squared differences (Fig. 3 box) or their mean (text).
    "merge_metric": ("sum", "mean"),
    # Merge pass: decisions on a snapshot (each codeword merges at most once per pass) or
    # sequential (merge, recompute neighbours, repeat until nothing merges).
    "merge_order": ("snapshot", "sequential"),
    # Nearest-neighbour pair: c_j is c_i's unique nearest neighbour (as written), or mutual.
    "merge_pair": ("one_way", "mutual"),
    # Eligibility traces at a trial's end: cleared (standard episodic TD(lambda)) or kept.
    "trace_reset": ("trial", "never"),
    # Greedy ties: uniformly random among the maxima, or the lowest action index.
    "tie_break": ("random", "first"),
    # Epsilon schedule over trials.
    "epsilon_schedule": ("linear", "exponential", "constant"),
    # What the append test compares with chi (TD-AVQ only; see TDAVQ._try_append): the
    # accumulated reward (Fig. 3), its discounted sum over the steps in the cell, or the TD
    # error the step would have as a transition to a new cell with c_t's values.
    "chi_signal": ("accumulated", "discounted", "td_error"),
    # Exploration (beyond the paper): epsilon-greedy, or temporally-extended epsilon-greedy
    # (ez-greedy; Dabney, Ostrovski and Barreto, ICLR 2021): an exploratory action is repeated
    # for n ~ zeta(ez_mu) steps (at most ez_max), which no greedy decision interrupts.
    "exploration": ("epsilon", "ez"),
    # Persistence (Fig. 3): the action is held until the cell changes (or the bump rule redraws
    # it); "none" re-decides epsilon-greedily on every step inside a cell (an ablation only:
    # TD updates still happen on cell changes).
    "persistence": ("cell", "none"),
}


@dataclass(frozen=True)
class LearnerConfig:
    """Parameters of one TD-AVQ (or uniform-grid) learner; validated on construction."""

    dim: int = 2
    n_actions: int = 4
    #: Per-dimension scale (units per metric unit): distances use x / scale, so metres and
    #: newtons can share one Euclidean metric. Empty = all ones.
    scale: tuple[float, ...] = ()
    chi: float = 0.5
    delta: float = 1.0
    rho: float = 0.01
    alpha: float = 0.1
    gamma: float = 0.95
    lam: float = 0.9
    q_init: float = 0.0
    epsilon_start: float = 1.0
    epsilon_end: float = 0.0
    epsilon_decay_trials: int = 1000
    epsilon_schedule: str = "linear"
    chi_test: str = "magnitude"
    td_reward: str = "accumulated"
    terminal_rule: str = "td"
    delta_test: str = "strict"
    bump_rule: str = "self_td"
    new_q: str = "init"
    merge_metric: str = "sum"
    merge_order: str = "snapshot"
    merge_pair: str = "one_way"
    trace_reset: str = "trial"
    tie_break: str = "random"
    chi_signal: str = "accumulated"
    exploration: str = "epsilon"
    persistence: str = "cell"
    #: ez-greedy: the zeta exponent mu (p(n) ~ n^-mu, > 1) and the longest repeat (steps).
    ez_mu: float = 2.0
    ez_max: int = 10000
    #: A state with any scaled component beyond +-state_limit is refused with a ValueError that
    #: names it: the quantizer's squared distances then stay far from overflow (1e300 m from a
    #: glitching odometry source would make them inf, and the comparisons meaningless).
    state_limit: float = 1e6
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.extra:
            raise ValueError(f"unknown learner option(s): {', '.join(sorted(self.extra))}")
        _check_int(self, "dim", 1)
        _check_int(self, "n_actions", 1)
        _check_int(self, "epsilon_decay_trials", 1)
        _check_int(self, "ez_max", 1)
        scale = tuple(float(s) for s in self.scale) if self.scale else (1.0,) * self.dim
        object.__setattr__(self, "scale", scale)
        if len(scale) != self.dim:
            raise ValueError(f"scale has {len(scale)} entries but dim is {self.dim}")
        if not all(math.isfinite(s) and s > 0 for s in scale):
            raise ValueError(f"scale entries must be finite and > 0, got {scale}")
        for name in ("chi", "delta", "rho", "q_init", "state_limit"):
            _check_float(self, name)
        if _check_float(self, "ez_mu") <= 1.0:
            raise ValueError(f"ez_mu must be > 1 (a zeta distribution), got {self.ez_mu}")
        if self.state_limit <= 0:
            raise ValueError(f"state_limit must be > 0, got {self.state_limit}")
        for name in ("delta", "rho"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name, lo, hi, lo_open in (
            ("alpha", 0.0, 1.0, True),
            ("gamma", 0.0, 1.0, True),
            ("lam", 0.0, 1.0, False),
            ("epsilon_start", 0.0, 1.0, False),
            ("epsilon_end", 0.0, 1.0, False),
        ):
            v = _check_float(self, name)
            if not (lo < v <= hi if lo_open else lo <= v <= hi):
                lo_s = "(" if lo_open else "["
                raise ValueError(f"{name} must be in {lo_s}{lo}, {hi}], got {v}")
        for name, choices in CHOICES.items():
            v = getattr(self, name)
            if v not in choices:
                raise ValueError(f"{name} must be one of {', '.join(choices)}; got {v!r}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LearnerConfig:
        """Build from a plain mapping; an unknown key is an error that names it."""
        known = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        kwargs = {k: v for k, v in d.items() if k in known}
        extra = {k: v for k, v in d.items() if k not in known}
        if "scale" in kwargs and kwargs["scale"] is not None:
            kwargs["scale"] = tuple(kwargs["scale"])
        return cls(**kwargs, extra=extra)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("extra")
        d["scale"] = list(self.scale)
        return d

    def replace(self, **changes: Any) -> LearnerConfig:
        return dataclasses.replace(self, **changes)

    def epsilon(self, trial: int) -> float:
        """Exploration rate for a trial (0-based), following the configured schedule."""
        e0, e1, n = self.epsilon_start, self.epsilon_end, self.epsilon_decay_trials
        if self.epsilon_schedule == "constant":
            return e0
        frac = min(max(trial, 0) / n, 1.0)
        if self.epsilon_schedule == "linear":
            return e0 + (e1 - e0) * frac
        # exponential: geometric interpolation from e0 to max(e1, 1e-3) over n trials
        floor = max(e1, 1e-3)
        if e0 <= floor:
            return e0
        return max(e1, e0 * (floor / e0) ** frac)


#: The most literal reading of Fig. 3 for every ambiguity (known not to work: see README).
FAITHFUL: dict[str, str] = {name: choices[0] for name, choices in CHOICES.items()}
FAITHFUL["epsilon_schedule"] = "linear"


def _check_int(cfg: LearnerConfig, name: str, minimum: int) -> int:
    v = getattr(cfg, name)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {v!r}")
    return v


def _check_float(cfg: LearnerConfig, name: str) -> float:
    v = getattr(cfg, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    object.__setattr__(cfg, name, float(v))
    return float(v)
