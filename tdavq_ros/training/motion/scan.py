"""A range scan as a move reads it: what lies in the path of travel (ROS-free).

Built once per ``sensor_msgs/LaserScan`` from its own geometry (``angle_min``,
``angle_increment``, ``range_min``, ``range_max``), in the scanner's frame, taken to be the
base's (x forward, y left; a TurtleBot3's ``base_scan`` is aligned so). Per REP 117 a reading
of -inf is an object closer than ``range_min`` (kept, at ``range_min``); +inf (nothing within
range), NaN (no valid reading) and anything outside [range_min, range_max] (some drivers write
0 for no return) are no return. A move turns the beams by the pose's yaw to its direction of
travel (``motion.Move.obstructed``). A scan is taken where the robot was at its stamp: the
session moves it to where the robot is now (``moved``) by the poses' motion since (a laser at
5 Hz is up to 0.2 s old, and a base turning at 1 rad/s turns 0.2 rad in that time).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class Scan:
    """The valid returns of one scan as points (m) in the scanner's frame."""

    def __init__(
        self, angle_min: float, angle_increment: float, range_min: float, range_max: float,
        ranges: Any,
    ) -> None:  # fmt: skip
        r = np.asarray(ranges, dtype=float)
        r = np.where(r == -np.inf, range_min, r)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= range_min) & (r <= range_max)
        if not (math.isfinite(angle_min) and math.isfinite(angle_increment)):
            ok[:] = False  # a scan whose geometry is garbage says nothing
        a = angle_min + angle_increment * np.flatnonzero(ok)
        self.x, self.y = r[ok] * np.cos(a), r[ok] * np.sin(a)

    def moved(self, dx: float, dy: float, dyaw: float) -> Scan:
        """The same returns seen from where the scanner is after moving by (dx, dy) m and
        turning by dyaw rad (in its frame at the scan's time)."""
        out = Scan.__new__(Scan)
        c, s = math.cos(dyaw), math.sin(dyaw)
        px, py = self.x - dx, self.y - dy
        out.x, out.y = c * px + s * py, c * py - s * px
        return out

    def ahead(self, direction: float, radius: float) -> float:
        """The distance (m) to the nearest return in the path along ``direction`` (rad, the
        scanner's frame) within ``radius`` of its line; inf when the path is clear."""
        if not len(self.x):
            return math.inf
        c, s = math.cos(direction), math.sin(direction)
        fwd = self.x * c + self.y * s
        side = self.y * c - self.x * s
        hit = (fwd > 0.0) & (np.abs(side) <= radius)
        return float(fwd[hit].min()) if hit.any() else math.inf

    def __len__(self) -> int:
        return len(self.x)
