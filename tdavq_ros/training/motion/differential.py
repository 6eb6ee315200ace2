"""A move on a differential or skid-steer base: turn in place, then drive (ROS-free).

Such a base obeys ``linear.x`` and ``angular.z`` only (TurtleBot3, Create 3, Jackal, Husky). A
move towards an action's heading first turns in place while its heading error exceeds
``rotate_to_heading_min_angle``, at ``rotate_to_heading_angular_vel``, slowing down so as to
stop at the heading within ``max_angular_accel`` (as Nav2's Regulated Pure Pursuit rotates to
heading); then it drives at ``speed``, steering by pure pursuit towards a point half a step
ahead on the move's line, so the base keeps to the line it was sent along rather than to a
parallel one. With ``allow_reversing`` a heading more than 90 degrees behind is driven
backwards instead of turning round.

A turn ends as ``turn_blocked`` when over its window (``stall_time``, or three quarter turns'
time at the turn's speed) the heading moved less than ``min_progress`` of a quarter turn: a
wedged base. The drive phase follows a holonomic move's rules (reached, a stall, an obstacle,
the timeout) with its stall window starting when it starts: a turn does not translate, so bumps
come from the drive phase only. The timeout counts from the move's start, the turn included.
A lattice move that ends blocked having driven along its line backs up to its start in
reverse, steering by pure pursuit, without turning; the drift of a turn in place is not undone
(a move blocked at its drive's start has driven nothing).
"""

from __future__ import annotations

import math
from typing import Any

from .move import OBSTACLE, QUARTER, TURN_BLOCKED, Cmd, Fit, Move, MoveLimits
from .poses import wrap

_EPS = 1e-9


class DiffMove(Move):
    """One action's move on a differential base, from the pose ``[x, y, yaw]`` it was decided
    at."""

    def __init__(
        self, action: int, direction: tuple[float, float], pose: Any, t: float, lim: MoveLimits,
        target: tuple[float, float] | None = None,
    ) -> None:  # fmt: skip
        super().__init__(action, direction, pose, t, lim, target)
        # the line to drive along: to the target, or one step along the direction
        tx, ty = target or (self.x0 + lim.step * self.dx, self.y0 + lim.step * self.dy)
        n = math.hypot(tx - self.x0, ty - self.y0)
        self.lx, self.ly = ((tx - self.x0) / n, (ty - self.y0) / n) if n > 0 else direction
        heading = math.atan2(self.ly, self.lx)
        self.sign = 1.0  # -1: driven backwards
        if lim.reverse and abs(wrap(heading - self.yaw)) > QUARTER:
            self.sign = -1.0
        self.face = heading if self.sign > 0 else wrap(heading + math.pi)  # the yaw to turn to
        self.turning = abs(wrap(self.face - self.yaw)) > lim.min_angle
        self._turned = 0.0  # rad turned since the start (unwrapped)
        self._turn = Fit(1)
        self._turn.add(0.0, 0.0)

    def travel(self) -> float:
        return self.yaw if self.sign > 0 else self.yaw + math.pi

    def cmd_along(self, v: Cmd) -> float:
        """Forward (or, reversing, backward) speed: along the move while it drives."""
        return 0.0 if self.turning or self.backing else self.sign * v[0]

    def path_heading(self) -> float:
        return math.atan2(self.ly, self.lx)

    def _end(self, out: str | None, t: float) -> str | None:
        """Mid-turn (a timeout), the move has driven nothing: no back-up."""
        return out if self.turning else super()._end(out, t)

    def home(self) -> bool:
        """Back at the start along the move's line (within what ``reach`` leaves of a step):
        what it drove is undone; a sideways offset (a skid-steer's turn in place drifts some
        centimetres) is left to the next move's lattice target, a differential base being
        unable to pursue a point beside it."""
        x, y = self.x - self.x0, self.y - self.y0
        return x * self.lx + y * self.ly <= self.lim.slack

    def observe(self, pose: Any, t: float, wrench: Any = None, scan: Any = None) -> str | None:
        yaw = float(pose[2])
        self._turned += wrap(yaw - self.yaw)
        self.yaw = yaw
        self.x, self.y = float(pose[0]), float(pose[1])
        if self.backing:
            return self.result if self.home() or self.astray() else self.timed_out(t)
        if not self.turning:
            return self._end(self._drive(pose, t, wrench, scan), t)
        lim = self.lim
        if abs(wrap(self.face - yaw)) > lim.min_angle:
            rel = t - self.t0
            self._turn.add(rel, self._turned)
            self._turn.trim(rel - lim.turn_stall_time)
            if rel >= lim.turn_stall_time * (1.0 - _EPS):
                w = self._turn.slopes()
                if w is not None and abs(w[0]) * lim.turn_stall_time < lim.min_progress * QUARTER:
                    return TURN_BLOCKED
            return self.timed_out(t)
        # facing the heading: drive from here, the stall window starting now
        self.turning = False
        self.t_drive = t
        self._windows(t, None)
        if self.obstructed(scan, starting=True):  # before the first forward command
            return OBSTACLE  # it drove nothing: nothing to back up (a turn's drift stays)
        return self._end(self._drive(pose, t, wrench, scan), t)

    def target(self) -> Cmd:
        """Turning: (0, 0, angular rate); driving: (forward speed, 0, pure pursuit's rate);
        backing up: (the reverse speed, 0, pure pursuit's rate towards the start)."""
        lim = self.lim
        if self.backing:
            return self._pursue(self.x0 - self.x, self.y0 - self.y, self.travel() + math.pi,
                                -self.sign, self.cruise(self.from_start()))  # fmt: skip
        if self.turning:
            err = wrap(self.face - self.yaw)
            w = min(lim.angular_speed, abs(err) / lim.period)
            if lim.angular_accel > 0.0:  # slow down so as to stop at the heading
                w = min(w, math.sqrt(2.0 * lim.angular_accel * abs(err)))
            return 0.0, 0.0, math.copysign(w, err)
        rx, ry = self.x - self.x0, self.y - self.y0
        ahead = rx * self.lx + ry * self.ly + 0.5 * lim.step  # the point to steer at, on the line
        return self._pursue(ahead * self.lx - rx, ahead * self.ly - ry, self.travel(), self.sign,
                            self.cruise(self.remaining()))  # fmt: skip

    def _pursue(self, px: float, py: float, h: float, sign: float, v: float) -> Cmd:
        """Pure pursuit of the point (px, py) away (m) at speed ``v``, travelling along heading
        ``h`` (the base's yaw, or its reverse when ``sign`` is -1): speed times the arc's
        curvature."""
        lim = self.lim
        c, s = math.cos(h), math.sin(h)
        fx, fy = px * c + py * s, py * c - px * s  # in the frame of travel
        d2 = fx * fx + fy * fy
        w = v * 2.0 * fy / d2 if d2 > 0.0 else 0.0
        w = min(max(w, -lim.angular_speed), lim.angular_speed)
        return sign * v, 0.0, w
