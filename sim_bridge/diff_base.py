"""A differential (or skid-steer) base for the sim's realistic mode (``base: differential``),
ROS-free: a unicycle in a maze that obeys ``linear.x`` and ``angular.z`` and ignores
``linear.y``, as TurtleBot3, Create 3, Jackal and Husky drivers do.

Its forward speed and turn rate follow the command with the first-order lag ``tau``, within
``max_accel`` / ``max_angular_accel`` and ``speed_limit`` / ``angular_speed_limit``, each
command taking effect ``latency`` after it arrives. Its wheels slip: each period the base moves
and turns by (1 + e) times what its encoders count, e ~ N(0, ``slip_noise``) per motion. Its
odometry integrates what the encoders count, so it drifts from the truth: forward motion along
its own heading only (a slide along a wall is not counted; at a wall the wheels stall, so a
stop is counted), and its report carries Gaussian noise on x and y (``pose_noise``) and on the
yaw (``yaw_noise``). At each reset the base is put down at rest with a heading drawn from a
stream of its own, and its odometry starts at the true pose (a homing routine that
re-localises).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np


def wrap(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class DiffBaseDynamics:
    """The base's forward speed (m/s) and turn rate (rad/s) over time, from its commands."""

    def __init__(self, s: Any) -> None:
        """``s``: the sim's settings (``tau``, ``latency``, the accelerations and limits)."""
        self.tau, self.latency = s.tau, s.latency
        self.limits = ((s.max_accel, s.speed_limit), (s.max_angular_accel, s.angular_speed_limit))
        self.v: tuple[float, float] = (0.0, 0.0)
        self.target: tuple[float, float] = (0.0, 0.0)
        self._queue: deque[tuple[float, tuple[float, float]]] = deque()

    def command(self, cmd: Any, t: float) -> None:
        """``(linear.x, linear.y, angular.z)`` that arrived at ``t``: linear.y is ignored."""
        w = float(cmd[2]) if len(cmd) > 2 else 0.0
        self._queue.append((t + self.latency, (float(cmd[0]), w)))

    def halt(self) -> None:
        self.v = self.target = (0.0, 0.0)
        self._queue.clear()

    def step(self, t: float, dt: float) -> tuple[float, float]:
        """(speed, turn rate) over (t - dt, t]: the command in effect at the interval's start,
        followed by the lag, then each rate's acceleration and its limit."""
        while self._queue and self._queue[0][0] <= t - dt + 1e-12:
            self.target = self._queue.popleft()[1]
        k = 1.0 - math.exp(-dt / self.tau) if self.tau > 0.0 else 1.0
        out = []
        for x, goal, (accel, limit) in zip(self.v, self.target, self.limits):
            d = (goal - x) * k
            if accel > 0.0:
                d = min(max(d, -accel * dt), accel * dt)
            x += d
            if limit > 0.0:
                x = min(max(x, -limit), limit)
            out.append(x)
        self.v = (out[0], out[1])
        return self.v


class DiffRobot:
    """A maze world driven as a differential base (the sim node's ``real``)."""

    def __init__(self, world: Any, s: Any, seed: int) -> None:
        if not hasattr(world, "glide"):
            raise ValueError("base: differential needs a maze world (the peg moves in any "
                             "direction at once)")  # fmt: skip
        self.world, self.s = world, s
        self.base = DiffBaseDynamics(s)
        self.unit = world.unit
        self.rng = np.random.default_rng(seed)  # slip and report noise
        self.headings = np.random.default_rng([seed, 1])  # a reset's heading: its own stream
        self.yaw = 0.0  # the true heading (rad)
        self.odo = np.zeros(3)  # what the odometry says: x, y (m), yaw (rad)
        self.reset()

    def command(self, cmd: Any, t: float) -> None:
        self.base.command(cmd, t)

    def reset(self) -> None:
        """After the world's reset: at rest, a new heading, the odometry at the truth."""
        self.base.halt()
        self.yaw = float(self.headings.uniform(-math.pi, math.pi))
        x, y = self.true_pose()
        self.odo[:] = (x, y, self.yaw)

    def true_pose(self) -> np.ndarray:
        """Where the robot really is (m)."""
        return self.world.observation(scan=False)["pose"]

    def true_yaw(self) -> float:
        return self.yaw

    def advance(self, t: float, period: float) -> tuple[bool, float]:
        """Drive over (t, t + period]; (a wall stopped it, metres moved)."""
        w, L, n = self.world, self.unit, self.s.substeps
        start = self.true_pose()
        h = period / n
        slip = self.s.slip_noise
        e_v, e_w = (float(e) for e in self.rng.normal(0.0, slip, 2)) if slip > 0 else (0.0, 0.0)
        contact = False
        for k in range(n):
            v, rate = self.base.step(t + (k + 1) * h, h)
            if not (v or rate):
                continue
            turn = rate * (1.0 + e_w) * h
            mid = self.yaw + 0.5 * turn
            x0, y0 = w._x, w._y
            ds = v * (1.0 + e_v) * h
            if ds:
                contact |= w.glide(ds * math.cos(mid) / L, ds * math.sin(mid) / L)
            self.yaw = wrap(self.yaw + turn)
            # the encoders: the forward motion the base made, 1 / (1 + e) of it, none sideways
            fwd = ((w._x - x0) * math.cos(mid) + (w._y - y0) * math.sin(mid)) * L / (1.0 + e_v)
            dth = turn / (1.0 + e_w)
            omid = self.odo[2] + 0.5 * dth
            self.odo[0] += fwd * math.cos(omid)
            self.odo[1] += fwd * math.sin(omid)
            self.odo[2] = wrap(self.odo[2] + dth)
        return contact, float(np.hypot(*(self.true_pose() - start)))

    def observation(self, scan: bool) -> dict[str, Any]:
        """What the base reports: its odometry, with noise, and the scan at the truth."""
        obs = dict(self.world.observation(scan))
        pose, yaw = self.odo[:2].copy(), float(self.odo[2])
        if self.s.pose_noise > 0.0:
            pose += self.rng.normal(0.0, self.s.pose_noise, 2)
        if self.s.yaw_noise > 0.0:
            yaw = wrap(yaw + float(self.rng.normal(0.0, self.s.yaw_noise)))
        obs["pose"], obs["yaw"] = pose, yaw
        return obs

    def velocity(self) -> tuple[float, float]:
        """What the encoders say the base does now: (speed, turn rate)."""
        return self.base.v
