"""Moves: each action executed as a motion primitive, so a decision is one completed step of
motion, not one control tick (ROS-free; the online session holds the running move).

At every control tick the move commands its direction at the commanded speed (clamped by
``max_speed``; ``accel`` ramps it) until one of:

- **reached**: the robot has gone ``reach`` of a task step along the move's direction;
- **blocked**: over the last ``stall_time`` the robot stood still: its speed, estimated by least
  squares over every pose in that window, stayed below ``min_progress`` steps per window. One
  noisy reading decides nothing, and a robot still moving the other way (lag, the last move's
  momentum, a late command) is not blocked: it is moving. Between the two thresholds (moving,
  not yet there) the move goes on: a hysteresis band;
- **timeout**: ``step_timeout`` has passed (treated as blocked, counted apart);
- **blocked** at once (the peg) when the wrench pushes against the direction of motion harder
  than ``contact_force``.

Only then does the trainer get one observation and learn one Fig. 3 step. A blocked move is the
task's bump. On the ideal sim (one full step per world step, or none against a wall) every
reached move takes one period and a blocked one ``stall_time``, during which the pose does not
change, so the learner sees exactly the headless run's observations.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from .online_status import OK, WARN, Status

REACHED, BLOCKED, TIMEOUT = "reached", "blocked", "timeout"
#: the planner settings a move's limits are made of
MOTION_SETTINGS = ("speed", "max_speed", "accel", "reach", "min_progress", "stall_time",
                   "step_timeout", "contact_force")  # fmt: skip
OUTCOMES = (REACHED, BLOCKED, TIMEOUT)
#: "stall_time: 0" and "step_timeout: 0" mean these many move times (one step at the speed)
AUTO_STALL_MOVES, AUTO_TIMEOUT_MOVES = 3.0, 10.0
_EPS = 1e-9


@dataclass(frozen=True)
class MoveLimits:
    """What a move needs from the settings, resolved to SI (step in m, speed in m/s)."""

    step: float
    speed: float
    accel: float
    reach: float
    min_progress: float
    stall_time: float
    step_timeout: float
    contact_force: float

    @classmethod
    def of(cls, s: Any, step_m: float, period: float) -> MoveLimits:
        """From ``PlannerSettings`` ``s``, a task step of ``step_m`` metres and the control
        period: ``speed`` 0 is one step per period, clamped by ``max_speed``; the automatic
        ``stall_time`` and ``step_timeout`` are multiples of the move time at that speed."""
        speed = s.speed or step_m / period
        if s.max_speed > 0.0:
            speed = min(speed, s.max_speed)
        move_time = step_m / speed
        return cls(
            step=step_m,
            speed=speed,
            accel=s.accel,
            reach=s.reach,
            min_progress=s.min_progress,
            stall_time=s.stall_time or AUTO_STALL_MOVES * move_time,
            step_timeout=s.step_timeout or AUTO_TIMEOUT_MOVES * move_time,
            contact_force=s.contact_force,
        )


class Move:
    """One action's motion primitive, from the pose where it was decided."""

    def __init__(
        self, action: int, direction: tuple[float, float], pose: Any, t: float, lim: MoveLimits
    ) -> None:
        self.action, self.lim = action, lim
        self.dx, self.dy = direction
        self.x0, self.y0 = float(pose[0]), float(pose[1])
        self.t0 = t
        self.progress = 0.0  # steps along the direction, at the last pose
        # poses of the stall window (times relative to t0, positions to the start) and their
        # running least-squares sums: constant work per pose, however many poses a window has
        self._win: deque[tuple[float, float, float]] = deque()
        self._sums = [0.0] * 6  # n, st, stt, sx, stx, sy ... (sty kept apart)
        self._sty = 0.0
        self._add(0.0, 0.0, 0.0)

    # -- the window ------------------------------------------------------------------------
    def _add(self, t: float, x: float, y: float) -> None:
        self._win.append((t, x, y))
        s = self._sums
        s[0] += 1.0
        s[1] += t
        s[2] += t * t
        s[3] += x
        s[4] += t * x
        s[5] += y
        self._sty += t * y

    def _drop(self) -> None:
        t, x, y = self._win.popleft()
        s = self._sums
        s[0] -= 1.0
        s[1] -= t
        s[2] -= t * t
        s[3] -= x
        s[4] -= t * x
        s[5] -= y
        self._sty -= t * y

    def speed(self) -> float | None:
        """The least-squares speed (m/s) over the window's poses; None with fewer than two."""
        n, st, stt, sx, stx, sy = self._sums
        den = n * stt - st * st
        if n < 2 or den <= _EPS * max(stt, 1.0) * n:
            return None
        vx = (n * stx - st * sx) / den
        vy = (n * self._sty - st * sy) / den
        return math.hypot(vx, vy)

    # -- the move ----------------------------------------------------------------------------
    def observe(self, pose: Any, t: float, wrench: Any = None) -> str | None:
        """A new pose (and wrench) at time ``t``: the outcome when the move ends, else None."""
        lim = self.lim
        x, y = float(pose[0]) - self.x0, float(pose[1]) - self.y0
        rel = t - self.t0
        self.progress = (x * self.dx + y * self.dy) / lim.step
        if self.progress >= lim.reach:
            return REACHED
        if lim.contact_force > 0.0 and wrench is not None:
            against = -(float(wrench[0]) * self.dx + float(wrench[1]) * self.dy)
            if against > lim.contact_force:
                return BLOCKED
        self._add(rel, x, y)
        while self._win and self._win[0][0] < rel - lim.stall_time - _EPS:
            self._drop()
        if rel >= lim.stall_time * (1.0 - _EPS):
            v = self.speed()
            if v is not None and v * lim.stall_time < lim.min_progress * lim.step:
                return BLOCKED
        return self.timed_out(t)

    def timed_out(self, t: float) -> str | None:
        """TIMEOUT once ``step_timeout`` has passed (checked on ticks without a pose too)."""
        if t - self.t0 >= self.lim.step_timeout * (1.0 - _EPS):
            return TIMEOUT
        return None

    def target(self) -> tuple[float, float]:
        """The velocity this move commands (m/s): its direction at the speed."""
        return self.dx * self.lim.speed, self.dy * self.lim.speed


def ramped(
    target: tuple[float, float], last: tuple[float, float], dt: float, accel: float
) -> tuple[float, float]:
    """``target``, reached from the ``last`` command at most ``accel`` m/s^2 over ``dt`` s
    (``accel`` 0: at once)."""
    if accel <= 0.0:
        return target
    ex, ey = target[0] - last[0], target[1] - last[1]
    gap, room = math.hypot(ex, ey), accel * max(dt, 0.0)
    if gap <= room:
        return target
    return last[0] + ex * room / gap, last[1] + ey * room / gap


class Decision(NamedTuple):
    """One ended move (``~/decision``): when it began and ended, its action and outcome, how far
    it got along its direction (steps), and the trial it belongs to."""

    t_start: float
    t_end: float
    action: int
    outcome: str
    progress: float
    trial: int


STOP = (0.0, 0.0)


class Motion:
    """The running move, the command ramp, and what the moves did (counted by outcome)."""

    def __init__(
        self,
        limits: MoveLimits,
        directions: Any,
        on_decision: Callable[[Decision], None] = lambda d: None,
    ) -> None:
        self.limits, self.directions, self.on_decision = limits, directions, on_decision
        self.move: Move | None = None
        self.held: str | None = None  # an outcome the learner has not taken yet (refused state)
        self.v: tuple[float, float] = STOP  # the last command
        self.t = 0.0
        self.counts = dict.fromkeys(OUTCOMES, 0)
        self.ends: deque[float] = deque(maxlen=100)  # end times of the last decisions
        self.last: deque[str] = deque(maxlen=100)

    def start(self, u: int, pose: Any, t: float) -> tuple[float, float]:
        """Begin action ``u``'s move where the robot is; its first command."""
        self.move = Move(u, self.directions[u], pose, t, self.limits)
        self.held = None
        return self.command(t)

    def command(self, t: float) -> tuple[float, float]:
        """The running move's velocity now, ramped from the last command."""
        v = ramped(self.move.target(), self.v, t - self.t, self.limits.accel)
        self.v, self.t = v, t
        return v

    def stop(self) -> tuple[float, float]:
        """No move: stop at once (never ramped)."""
        self.move = None
        self.held = None
        self.v = STOP
        return STOP

    def hold(self, outcome: str | None) -> tuple[float, float]:
        """The learner refused the state: stand still, keep the outcome for the next pose."""
        self.held = outcome
        self.v = STOP
        return STOP

    def set_limits(self, limits: MoveLimits) -> None:
        """New limits, for the running move as well."""
        self.limits = limits
        if self.move is not None:
            self.move.lim = limits

    def ended(self, outcome: str, t: float, trial: int) -> None:
        """The learner has taken the move's outcome: count it and report it."""
        m = self.move
        self.counts[outcome] += 1
        self.ends.append(t)
        self.last.append(outcome)
        self.on_decision(Decision(m.t0, t, m.action, outcome, m.progress, trial))

    def rate(self) -> float:
        """Decisions per second over the last ones."""
        if len(self.ends) < 2 or self.ends[-1] <= self.ends[0]:
            return 0.0
        return (len(self.ends) - 1) / (self.ends[-1] - self.ends[0])

    def status(self) -> Status:
        n = len(self.last)
        bumps = 100.0 * sum(o != REACHED for o in self.last) / n if n else 0.0
        timeouts = sum(o == TIMEOUT for o in self.last)
        lim = self.limits
        return Status(
            "motion",
            WARN if n and timeouts > n // 4 else OK,
            f"{self.rate():.1f} decisions/s, {bumps:.0f} bumps per 100",
            {
                "decisions_per_s": f"{self.rate():.2f}",
                "reached": self.counts[REACHED],
                "blocked": self.counts[BLOCKED],
                "timed_out": self.counts[TIMEOUT],
                "bumps_per_100": f"{bumps:.1f}",
                "speed": f"{lim.speed:.3g}",
                "stall_time": f"{lim.stall_time:.3g}",
                "step_timeout": f"{lim.step_timeout:.3g}",
            },
        )
