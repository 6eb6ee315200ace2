"""The running move: which move is under way, its command ramp, and what the ended moves did
(counted by outcome, reported as ``~/decision``). ROS-free; the online session holds one."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

from ..online_status import OK, WARN, Status
from .differential import DiffMove
from .move import (
    BLOCKED,
    DIFFERENTIAL,
    OBSTACLE,
    OUTCOMES,
    REACHED,
    STOP,
    TIMEOUT,
    TURN_BLOCKED,
    Cmd,
    Move,
    MoveLimits,
    lattice_target,
    ramped,
    ramped_turn,
)


class Decision(NamedTuple):
    """One ended move (``~/decision``): when it began and ended, its action and outcome, how far
    it got along its direction (steps), the trial it belongs to, and how long it turned (s)."""

    t_start: float
    t_end: float
    action: int
    outcome: str
    progress: float
    trial: int
    turn_time: float = 0.0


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
        self.v: Cmd = STOP  # the last command
        self.t = 0.0
        self.counts = dict.fromkeys(OUTCOMES, 0)
        self.turning = 0.0  # s spent turning in place, over every ended move
        self.ends: deque[float] = deque(maxlen=100)  # end times of the last decisions
        self.last: deque[str] = deque(maxlen=100)

    def start(self, u: int, pose: Any, t: float, scan: Any = None,
              lattice: Any = None) -> Cmd | str:  # fmt: skip
        """Begin action ``u``'s move where the robot is: its first command, or OBSTACLE when a
        scan shows its path blocked already (the move ends before it began). ``lattice``: the
        ``motion.lattice.Lattice`` the move ends on (None: one step on)."""
        lim, d = self.limits, self.directions[u]
        target = None if lattice is None else lattice_target(pose, d, lattice)
        if lim.drive == DIFFERENTIAL:
            self.move = DiffMove(u, d, pose, t, lim, target)
        else:
            self.move = Move(u, d, pose, t, lim, target)
        self.held = None
        if self.move.obstructed(scan, starting=True):  # before it turns, for a differential
            return OBSTACLE
        return self.command(t)

    def command(self, t: float) -> Cmd:
        """The running move's velocity now, ramped from the last command."""
        vx, vy, wz = self.move.target()
        dt, lim = t - self.t, self.limits
        vx, vy = ramped((vx, vy), (self.v[0], self.v[1]), dt, lim.accel)
        if wz or self.v[2]:
            wz = ramped_turn(wz, self.v[2], dt, lim.angular_accel)
        self.v, self.t = (vx, vy, wz), t
        self.move.commanded(t, self.v)
        return self.v

    def stop(self) -> Cmd:
        """No move: stop at once (never ramped)."""
        self.move = None
        self.held = None
        self.v = STOP
        return STOP

    def hold(self, outcome: str | None) -> Cmd:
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
        turn = (t if m.turning else m.t_drive) - m.t0
        self.turning += turn
        self.on_decision(Decision(m.t0, t, m.action, outcome, m.progress, trial, turn))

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
                "turn_blocked": self.counts[TURN_BLOCKED],
                "obstacle": self.counts[OBSTACLE],
                "bumps_per_100": f"{bumps:.1f}",
                "turning_s": f"{self.turning:.1f}",
                "drive": lim.drive,
                "speed": f"{lim.speed:.3g}",
                "stall_time": f"{lim.stall_time:.3g}",
                "step_timeout": f"{lim.step_timeout:.3g}",
            },
        )
