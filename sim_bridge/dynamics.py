"""How a real base follows velocity commands, for the sim node's realistic mode (ROS-free).

The ideal sim moves one full task step per world step in the commanded direction. A real base
does not: its velocity follows the command with a first-order lag ``tau``, within an
acceleration limit ``max_accel`` and a speed limit ``speed_limit``; a command takes effect
``latency`` seconds after it arrives; its odometry comes at ``odom_rate`` on its own clock
(``clock_offset``), with Gaussian noise ``pose_noise`` on each axis. ``BaseDynamics`` is that
base; the sim node steps it at ``substeps`` per period and moves the world by what it returns.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

Vec = tuple[float, float]


class BaseDynamics:
    """The base's velocity (m/s) over time, from the commands it was given."""

    def __init__(self, s: Any, seed: int) -> None:
        """``s``: the sim's settings (``tau``, ``max_accel``, ``speed_limit``, ``latency``,
        ``pose_noise``)."""
        self.tau, self.max_accel, self.speed_limit = s.tau, s.max_accel, s.speed_limit
        self.latency, self.noise = s.latency, s.pose_noise
        self.v: Vec = (0.0, 0.0)
        self.target: Vec = (0.0, 0.0)
        self._queue: deque[tuple[float, Vec]] = deque()
        self.rng = np.random.default_rng(seed)

    def command(self, v: Any, t: float) -> None:
        """A velocity command ``(linear.x, linear.y[, angular.z])`` that arrived at ``t``: its
        planar part takes effect at ``t + latency`` (this base does not turn)."""
        self._queue.append((t + self.latency, (float(v[0]), float(v[1]))))

    def halt(self) -> None:
        """A reset puts the base down at rest, with no command pending."""
        self.v = self.target = (0.0, 0.0)
        self._queue.clear()

    def step(self, t: float, dt: float) -> Vec:
        """The velocity over (t - dt, t]: the latest command in effect at the interval's start
        (due by ``t - dt``) is the target; the velocity moves towards it by the first-order lag,
        then the limits apply. (Due by ``t`` applied a command up to one substep before its
        latency had passed: at 10 substeps per 0.1 s period, 10 ms early.)"""
        while self._queue and self._queue[0][0] <= t - dt + 1e-12:
            self.target = self._queue.popleft()[1]
        (vx, vy), (gx, gy) = self.v, self.target
        k = 1.0 - math.exp(-dt / self.tau) if self.tau > 0.0 else 1.0
        dx, dy = (gx - vx) * k, (gy - vy) * k
        if self.max_accel > 0.0:
            room, dv = self.max_accel * dt, math.hypot(dx, dy)
            if dv > room:
                dx, dy = dx * room / dv, dy * room / dv
        vx, vy = vx + dx, vy + dy
        speed = math.hypot(vx, vy)
        if self.speed_limit > 0.0 and speed > self.speed_limit:
            vx, vy = vx * self.speed_limit / speed, vy * self.speed_limit / speed
        self.v = (vx, vy)
        return self.v

    def odometry(self, pose: Any) -> np.ndarray:
        """What the base reports for a true pose (metres): with its noise."""
        p = np.asarray(pose, dtype=float)
        if self.noise <= 0.0:
            return p.copy()
        return p + self.rng.normal(0.0, self.noise, size=p.shape)


class RealisticRobot:
    """A world driven as a real base: its velocity from ``BaseDynamics``, its motion the world's
    continuous one (the maze's ``glide``, the peg's ``push`` per physics step)."""

    def __init__(self, world: Any, s: Any, seed: int) -> None:
        self.world, self.s = world, s
        self.base = BaseDynamics(s, seed)
        self.unit = world.unit
        self.maze = hasattr(world, "glide")

    def command(self, v: Vec, t: float) -> None:
        self.base.command(v, t)

    def reset(self) -> None:
        self.base.halt()

    def true_pose(self) -> np.ndarray:
        """Where the robot (or the peg's tip) really is, metres."""
        return (
            self.world.observation(scan=False)["pose"] if self.maze else self.world.tip * self.unit
        )

    def advance(self, t: float, period: float) -> tuple[bool, float]:
        """Move the robot over (t, t + period]; (a wall or contact stopped it, metres moved)."""
        start = self.true_pose()
        contact = False
        if self.maze:
            n = self.s.substeps
            h = period / n
            for k in range(n):
                vx, vy = self.base.step(t + (k + 1) * h, h)
                if vx or vy:
                    contact |= self.world.glide(vx * h / self.unit, vy * h / self.unit)
        else:
            h = self.world.params.dt
            n = max(1, round(period / h))
            for k in range(n):
                vx, vy = self.base.step(t + (k + 1) * h, h)
                clamped = self.world.push(vx * h / self.unit, vy * h / self.unit)
                contact |= clamped or self.world.touching
        moved = float(np.hypot(*(self.true_pose() - start)))
        return contact, moved

    def observation(self, scan: bool) -> dict[str, np.ndarray]:
        """What the base reports now: the observation with its noisy pose."""
        obs = dict(self.world.observation(scan) if self.maze else self.world.observation())
        obs["pose"] = self.base.odometry(obs["pose"])
        return obs
