"""A move's pieces (ROS-free): its limits resolved from the settings, the running fit of its
stall window, the lattice it ends on, the holonomic move itself and the command ramps. The
package's ``__init__`` says what a move is, ``running.py`` holds the running one and
``differential.py`` is the move of a base that turns in place."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from ..settings import DRIVES
from .lattice import Lattice

HOLONOMIC, DIFFERENTIAL = DRIVES
REACHED, BLOCKED, TIMEOUT = "reached", "blocked", "timeout"
TURN_BLOCKED, OBSTACLE = "turn_blocked", "obstacle"
#: a move ended by a localiser's jump (``map_pose``): no learner step is taken for it
RELOCALIZED = "relocalized"
#: every outcome; its index is its code in ``~/decision``
OUTCOMES = (REACHED, BLOCKED, TIMEOUT, TURN_BLOCKED, OBSTACLE, RELOCALIZED)
#: the planner settings a move's limits are made of
MOTION_SETTINGS = ("speed", "max_speed", "accel", "reach", "min_progress", "stall_time",
                   "step_timeout", "contact_force", "rotate_to_heading_angular_vel",
                   "max_angular_accel", "rotate_to_heading_min_angle", "allow_reversing",
                   "stop_distance", "robot_radius", "move_target",
                   "approach_velocity_scaling_dist", "min_approach_linear_velocity",
                   "halt_time")  # fmt: skip
#: the halt rule judges a drive that never got going after these many halt_times of it
HALT_LAG = 3.0
#: "stall_time: 0" and "step_timeout: 0" mean these many move times (one step at the speed;
#: a differential turn's window: quarter turns at the turn's speed)
AUTO_STALL_MOVES, AUTO_TIMEOUT_MOVES = 3.0, 10.0
QUARTER = math.pi / 2
_EPS = 1e-9

Cmd = tuple[float, float, float]
STOP: Cmd = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class MoveLimits:
    """What a move needs from the settings, resolved to SI (step in m, speed in m/s, angles in
    rad)."""

    step: float
    speed: float
    accel: float
    reach: float
    min_progress: float
    stall_time: float
    step_timeout: float
    contact_force: float
    drive: str = HOLONOMIC
    angular_speed: float = 1.8
    angular_accel: float = 0.0
    min_angle: float = 0.1
    reverse: bool = False  # allow_reversing
    turn_stall_time: float = 0.0
    stop_at: float = 0.0  # stop_distance
    radius: float = 0.0  # robot_radius
    period: float = 0.1
    back_up: bool = False
    approach: float = 0.0  # approach_velocity_scaling_dist
    approach_floor: float = 0.05  # min_approach_linear_velocity
    halt: float = 0.0  # halt_time

    @property
    def slack(self) -> float:
        """What ``reach`` leaves of a step (m): how near its point a move counts as there."""
        return (1.0 - self.reach) * self.step

    @classmethod
    def of(cls, s: Any, step_m: float, period: float, lattice: bool = False) -> MoveLimits:
        """From ``PlannerSettings`` ``s``, a task step of ``step_m`` metres and the control
        period: ``speed`` 0 is one step per period, clamped by ``max_speed``; the automatic
        ``stall_time`` and ``step_timeout`` are multiples of the move time at that speed (a
        differential turn's window: of a quarter turn's time; its timeout: plus a half turn).
        ``lattice``: moves go between lattice points, so a blocked one backs up to its start."""
        speed = s.speed or step_m / period
        if s.max_speed > 0.0:
            speed = min(speed, s.max_speed)
        move_time = step_m / speed
        w = s.rotate_to_heading_angular_vel
        turning = s.drive == DIFFERENTIAL
        return cls(
            step=step_m,
            speed=speed,
            accel=s.accel,
            reach=s.reach,
            min_progress=s.min_progress,
            stall_time=s.stall_time or AUTO_STALL_MOVES * move_time,
            step_timeout=s.step_timeout
            or AUTO_TIMEOUT_MOVES * move_time + (math.pi / w if turning else 0.0),
            contact_force=s.contact_force,
            drive=s.drive,
            angular_speed=w,
            angular_accel=s.max_angular_accel,
            min_angle=s.rotate_to_heading_min_angle,
            reverse=s.allow_reversing,
            turn_stall_time=s.stall_time or AUTO_STALL_MOVES * QUARTER / w,
            stop_at=s.stop_distance,
            radius=s.robot_radius,
            period=period,
            back_up=lattice,
            approach=s.approach_velocity_scaling_dist,
            approach_floor=s.min_approach_linear_velocity,
            halt=s.halt_time,
        )


class Fit:
    """Least-squares slopes over a sliding window of samples ``(t, v1, ...)`` of ``channels``
    values each: running sums, so constant work per sample however many a window holds."""

    def __init__(self, channels: int) -> None:
        self.win: deque[tuple[float, ...]] = deque()
        self.n = self.st = self.stt = 0.0
        self.sv = [0.0] * channels
        self.stv = [0.0] * channels

    def add(self, t: float, *values: float) -> None:
        self.win.append((t, *values))
        self.n += 1.0
        self.st += t
        self.stt += t * t
        for i, v in enumerate(values):
            self.sv[i] += v
            self.stv[i] += t * v

    def trim(self, since: float) -> None:
        """Drop the samples older than ``since``."""
        while self.win and self.win[0][0] < since - _EPS:
            t, *values = self.win.popleft()
            self.n -= 1.0
            self.st -= t
            self.stt -= t * t
            for i, v in enumerate(values):
                self.sv[i] -= v
                self.stv[i] -= t * v

    def slopes(self) -> list[float] | None:
        """Each value's slope per unit of t; None with fewer than two distinct times."""
        n, st, stt = self.n, self.st, self.stt
        den = n * stt - st * st
        if n < 2 or den <= _EPS * max(stt, 1.0) * n:
            return None
        return [(n * stv - st * sv) / den for sv, stv in zip(self.sv, self.stv)]


def lattice_target(
    pose: Any, direction: tuple[float, float], lattice: Lattice
) -> tuple[float, float]:
    """Where a move of one step along ``direction`` from ``pose`` should end on ``lattice``:
    its point nearest to one step on (so a move that began past or short of a lattice point
    ends on one)."""
    s = lattice.step
    return lattice.nearest(float(pose[0]) + s * direction[0], float(pose[1]) + s * direction[1])


class Move:
    """One action's motion primitive on a holonomic base, from the pose where it was decided,
    to one step along its direction, or to ``target`` (``lattice_target``). With ``back_up``
    (lattice moves) a move that ends blocked, timed out or at an obstacle away from its start
    first backs up to it (within what ``reach`` leaves of a step, or until another
    ``step_timeout``): on a lattice a blocked move leaves the robot where it was, as on the
    ideal sim, not wherever the wall stopped it. A back-up that takes the robot farther from
    its start than it began (a pursuit gone astray, a base pushed) ends there."""

    turning = False  # a differential move's turn in place is running
    backing = False  # a blocked move backs up to its start

    def __init__(
        self, action: int, direction: tuple[float, float], pose: Any, t: float, lim: MoveLimits,
        target: tuple[float, float] | None = None,
    ) -> None:  # fmt: skip
        self.action, self.lim = action, lim
        self.dx, self.dy = direction
        self.x0, self.y0 = float(pose[0]), float(pose[1])
        self.x, self.y = self.x0, self.y0  # the latest position
        self.target_xy = target
        # steps beyond one that the target lies along the direction (0 for one step on)
        self.extra = 0.0
        if target is not None:
            ex, ey = target[0] - self.x0, target[1] - self.y0
            self.extra = (ex * self.dx + ey * self.dy) / lim.step - 1.0
        self.yaw = float(pose[2]) if len(pose) > 2 else 0.0  # the latest heading (rad)
        self.t0 = self.t_drive = t  # t_drive: when the drive phase began (after any turn)
        self.progress = 0.0  # steps along the direction, at the last pose
        self._windows(t, 0.0)

    def _windows(self, t: float, at: float | None) -> None:
        """Start the stall and halt windows at ``t`` (a drive's start, or a relocalised pose
        that made the positions before it meaningless); ``at``: their first sample's time
        (relative to t0) at the start position, or None (the next pose is the first)."""
        self.t_win = t
        # poses of the stall window and the halt window (times relative to t0, positions to
        # the start), the commanded speeds along the move of the last halt_time
        self._fit, self._short = Fit(2), Fit(2)
        if at is not None:
            self._fit.add(at, 0.0, 0.0)
            self._short.add(at, 0.0, 0.0)
        self._cmds: deque[tuple[float, float]] = deque()
        self.under_way = False  # it has gone at half the commanded speed (the halt rule)

    def speed(self) -> float | None:
        """The least-squares speed (m/s) over the window's poses; None with fewer than two."""
        v = self._fit.slopes()
        return None if v is None else math.hypot(v[0], v[1])

    def along(self) -> float | None:
        """The least-squares speed (m/s) along the move's direction, either way, over the
        window's poses; None with fewer than two. A base sliding along a wall it pushes into
        makes no progress, though it moves; one still moving the other way (lag, a late
        command) is moving, not blocked."""
        v = self._fit.slopes()
        return None if v is None else abs(v[0] * self.dx + v[1] * self.dy)

    def travel(self) -> float:
        """The direction of travel (rad, the pose's frame)."""
        return math.atan2(self.dy, self.dx)

    def observe(self, pose: Any, t: float, wrench: Any = None, scan: Any = None) -> str | None:
        """A new pose (and wrench, and scan) at time ``t``: the outcome when the move ends,
        else None."""
        if len(pose) > 2:
            self.yaw = float(pose[2])
        if self.backing:
            self.x, self.y = float(pose[0]), float(pose[1])
            return self.result if self.home() or self.astray() else self.timed_out(t)
        return self._end(self._drive(pose, t, wrench, scan), t)

    def from_start(self) -> float:
        """How far (m) the robot is from where the move began."""
        return math.hypot(self.x0 - self.x, self.y0 - self.y)

    def home(self) -> bool:
        """Back at the start (within what ``reach`` leaves of a step)."""
        return self.from_start() <= self.lim.slack

    def astray(self) -> bool:
        """Backing up, the robot is farther from the start than when it began (by more than
        what ``reach`` leaves of a step): the back-up is not bringing it back."""
        return self.from_start() > self.back_from + self.lim.slack

    def _end(self, out: str | None, t: float) -> str | None:
        """A drive phase's outcome, unless it must back up first (``back_up``: a blocked kind
        of outcome that drove the robot along the move's line, away from its start)."""
        if out is None or out == REACHED or not self.lim.back_up or self.home():
            return out
        self.backing, self.result, self.t_back = True, out, t
        self.back_from = self.from_start()
        return None

    def _drive(self, pose: Any, t: float, wrench: Any, scan: Any) -> str | None:
        """The drive phase's rules (both drives): reached, contact, obstacle, stall, timeout."""
        lim = self.lim
        self.x, self.y = float(pose[0]), float(pose[1])
        x, y = self.x - self.x0, self.y - self.y0
        rel = t - self.t0
        self.progress = (x * self.dx + y * self.dy) / lim.step
        if self.progress >= lim.reach + self.extra:
            return REACHED
        if lim.contact_force > 0.0 and wrench is not None:
            against = -(float(wrench[0]) * self.dx + float(wrench[1]) * self.dy)
            if against > lim.contact_force:
                return BLOCKED
        if self.obstructed(scan):
            return OBSTACLE
        self._fit.add(rel, x, y)
        self._fit.trim(rel - lim.stall_time)
        if self._halted(t, rel, x, y):
            return BLOCKED
        if t - self.t_win >= lim.stall_time * (1.0 - _EPS):
            v = self.along()
            if v is not None and v * lim.stall_time < lim.min_progress * lim.step:
                return BLOCKED
        return self.timed_out(t)

    def rebase(self, t: float) -> None:
        """The pose was corrected under the running move (a localiser's small jump): its
        drive windows start anew at ``t``, the positions before the correction no longer
        comparable with those after."""
        if not self.turning and not self.backing:
            self._windows(t, None)

    def commanded(self, t: float, v: Cmd) -> None:
        """The command sent at ``t`` (the halt rule compares the motion with it)."""
        if self.lim.halt > 0.0:
            c = self._cmds
            c.append((t - self.t0, self.cmd_along(v)))
            while len(c) > 1 and c[1][0] <= t - self.t0 - self.lim.halt:
                c.popleft()

    def cmd_along(self, v: Cmd) -> float:
        """A command's speed along the move's direction (m/s)."""
        return v[0] * self.dx + v[1] * self.dy

    def _halted(self, t: float, rel: float, x: float, y: float) -> bool:
        """The halt rule (``halt_time``): a move that got going, at half its command or more,
        then went slower than ``min_progress`` of the smallest command of the last halt_time
        over a whole window of it has run into something; so has one that never got going in
        ``HALT_LAG`` halt times of driving (a base still gathering speed, lag or latency, has
        that long). It is seen in about halt_time after a contact, where the stall window
        takes stall_time: a base pressed into a wall at a slant slides along it, and its
        odometry counts some of the slide as creeping progress that stall_time's window of
        a whole step can take for motion."""
        lim = self.lim
        if lim.halt <= 0.0 or not self._cmds:
            return False
        f = self._short
        f.add(rel, x, y)
        f.trim(rel - lim.halt)
        v = f.slopes()
        if v is None:
            return False
        along = v[0] * self.dx + v[1] * self.dy
        now = self._cmds[-1][1]
        if now >= lim.approach_floor and along >= 0.5 * now:
            self.under_way = True
        driven = t - self.t_win
        if driven < lim.halt * (1.0 - _EPS):
            return False
        if not (self.under_way or driven >= HALT_LAG * lim.halt * (1.0 - _EPS)):
            return False
        low = min(c for _, c in self._cmds)
        return low > 0.0 and along < lim.min_progress * low

    def obstructed(self, scan: Any, starting: bool = False) -> bool:
        """A scan return in the way of the move (off without a scan or ``stop_distance``):
        within ``robot_radius`` of its line of travel and nearer than the robot's front will be
        at the move's end (its target plus robot_radius; a return beyond is not in the way,
        whatever stop_distance says, so no margin cuts a lattice point off). Under way, the
        move ends once such a return is within ``stop_distance``; ``starting`` (before its
        first forward command), at once: a move whose end the robot cannot reach without
        touching never starts (the ideal sim's cast of the whole move)."""
        lim = self.lim
        if scan is None or lim.stop_at <= 0.0:
            return False
        reach, heading = lim.stop_at, self.travel()
        end = self.remaining() + lim.radius  # the robot's front at the end: beyond, nothing
        if starting:  # along the line to the end, whichever way the base faces now
            return scan.ahead(self.path_heading() - self.yaw, lim.radius) <= end
        return scan.ahead(heading - self.yaw, lim.radius) <= min(reach, end)

    def path_heading(self) -> float:
        """The heading (rad) of the move's line of travel."""
        return math.atan2(self.dy, self.dx)

    def remaining(self) -> float:
        """How far (m) the move still has to go along its direction: to its target, or to one
        step from its start."""
        if self.target_xy is None:
            return (1.0 - self.progress) * self.lim.step
        ex, ey = self.target_xy[0] - self.x, self.target_xy[1] - self.y
        return ex * self.dx + ey * self.dy

    def timed_out(self, t: float) -> str | None:
        """TIMEOUT once ``step_timeout`` has passed (checked on ticks without a pose too); a
        back-up's outcome once it has backed up for ``step_timeout``."""
        lim = self.lim
        if self.backing:
            return self.result if t - self.t_back >= lim.step_timeout * (1.0 - _EPS) else None
        if t - self.t0 >= lim.step_timeout * (1.0 - _EPS):
            return self._end(TIMEOUT, t)
        return None

    def cruise(self, left: float) -> float:
        """The speed (m/s) with ``left`` metres to go: ``speed``, falling in proportion within
        the approach distance (not below its floor)."""
        lim = self.lim
        if lim.approach <= 0.0 or left >= lim.approach:
            return lim.speed
        return min(lim.speed, max(lim.approach_floor, lim.speed * max(left, 0.0) / lim.approach))

    def target(self) -> Cmd:
        """The velocity this move commands now (m/s): its direction at the speed, or towards
        its target (backing up: its start) from where the robot is."""
        if self.backing:
            ex, ey, n = self.x0 - self.x, self.y0 - self.y, self.from_start()
            v = self.cruise(n)
            return (ex * v / n, ey * v / n, 0.0) if n > _EPS else STOP
        v = self.cruise(self.remaining())
        if self.target_xy is None:
            return self.dx * v, self.dy * v, 0.0
        ex, ey = self.target_xy[0] - self.x, self.target_xy[1] - self.y
        n = math.hypot(ex, ey)
        if n <= _EPS:
            return self.dx * v, self.dy * v, 0.0
        return ex * v / n, ey * v / n, 0.0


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


def ramped_turn(target: float, last: float, dt: float, accel: float) -> float:
    """An angular rate ``target`` reached from ``last`` at most ``accel`` rad/s^2 over ``dt``."""
    if accel <= 0.0:
        return target
    room = accel * max(dt, 0.0)
    return min(max(target, last - room), last + room)
