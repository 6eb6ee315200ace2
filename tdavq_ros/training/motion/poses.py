"""Where the robot is in the map, at the odometry's rate, from a localiser that speaks only when
the robot moves (ROS-free).

Nav2's AMCL publishes its ``amcl_pose`` once (latched) when it starts and then only after the
base has moved ``update_min_d`` (0.25 m) or turned ``update_min_a`` (0.2 rad), each pose stamped
with the scan it used. A robot's map-frame pose at any moment is the localiser's last pose
composed with the odometry's motion since that pose's stamp: what TF's map -> odom transform
gives (``T = fix * odom(stamp)^-1``, then ``map pose = T * odom now``). No tf2 wheel exists on
PyPI, so the two topics are composed here (``Localizer``); ``PoseHistory`` keeps the odometry
of the last seconds to read it at a fix's stamp, and tells a scan how far the robot has moved
since it was taken.

Poses are ``(x, y, yaw)`` in metres and radians (REP 103).
"""

from __future__ import annotations

import math
from collections import deque

Pose = tuple[float, float, float]


def wrap(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compose(a: Pose, b: Pose) -> Pose:
    """The planar pose ``a * b``: ``b`` given in ``a``'s frame, in ``a``'s parent."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2])


def invert(a: Pose) -> Pose:
    """The planar pose ``a^-1``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return -c * a[0] - s * a[1], s * a[0] - c * a[1], wrap(-a[2])


class PoseHistory:
    """The poses of one input over the last ``span`` seconds of its stamps, for reading where
    the robot was at another input's stamp."""

    def __init__(self, span: float = 5.0) -> None:
        self.span = span
        self.poses: deque[tuple[float, Pose]] = deque()

    def add(self, stamp: float, pose: Pose) -> None:
        """A new pose (stamps come in order: the input gate refuses older ones)."""
        p = self.poses
        p.append((stamp, pose))
        while len(p) > 2 and p[1][0] < stamp - self.span:
            p.popleft()

    def at(self, stamp: float) -> Pose | None:
        """The pose at ``stamp``: interpolated between the two around it (the yaw the short
        way), the first before the history and the last after it; None when empty."""
        p = self.poses
        if not p:
            return None
        if stamp >= p[-1][0]:
            return p[-1][1]
        if stamp <= p[0][0]:
            return p[0][1]
        lo, hi = 0, len(p) - 1  # p[lo] <= stamp < p[hi]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if p[mid][0] <= stamp:
                lo = mid
            else:
                hi = mid
        (t0, a), (t1, b) = p[lo], p[hi]
        f = (stamp - t0) / (t1 - t0)
        return (
            a[0] + f * (b[0] - a[0]),
            a[1] + f * (b[1] - a[1]),
            wrap(a[2] + f * wrap(b[2] - a[2])),
        )

    def since(self, stamp: float) -> Pose | None:
        """The motion from ``stamp`` to the newest pose, in the robot's frame at ``stamp``."""
        then = self.at(stamp)
        return None if then is None else compose(invert(then), self.poses[-1][1])

    def clear(self) -> None:
        self.poses.clear()


class Localizer:
    """The map-frame pose from a localiser's fixes and the odometry (TF's map -> odom).

    ``odometry`` takes each odometry pose and answers the map pose, or None before the first
    fix; ``fix`` takes a localiser pose (the map frame) and answers how far it moved the
    robot's map pose now (m), so the caller can end a move over a relocalisation jump.
    ``travel`` is how far the odometry has carried the map pose since the last fix.
    """

    def __init__(self) -> None:
        self.odom = PoseHistory()
        self.map_odom: Pose | None = None  # T: the odom frame's pose in the map
        self.fixes = 0
        self.last_jump = 0.0
        self.travel = 0.0  # m of odometry since the last fix's stamp
        self._pending: tuple[float, Pose] | None = None  # a fix before any odometry

    def odometry(self, stamp: float, pose: Pose) -> Pose | None:
        """A new odometry pose: the map pose now, or None while there is no fix."""
        last = self.odom.poses[-1][1] if self.odom.poses else None
        self.odom.add(stamp, pose)
        if last is not None:
            self.travel += math.hypot(pose[0] - last[0], pose[1] - last[1])
        if self._pending is not None:
            self.fix(*self._pending)
        return self.map_pose()

    def map_pose(self) -> Pose | None:
        if self.map_odom is None or not self.odom.poses:
            return None
        return compose(self.map_odom, self.odom.poses[-1][1])

    def fix(self, stamp: float, pose: Pose) -> float:
        """A localiser pose at ``stamp``: the new map -> odom transform; the distance (m) it
        moved the map pose now (0 for the first, or while there is no odometry yet)."""
        then = self.odom.at(stamp)
        if then is None:  # no odometry yet: applied with the first
            self._pending = (stamp, pose)
            return 0.0
        self._pending = None
        before = self.map_pose()
        self.map_odom = compose(pose, invert(then))
        self.fixes += 1
        # the odometry since the fix's stamp (a fix arrives after its scan was taken)
        now = self.odom.poses[-1][1]
        self.travel = math.hypot(now[0] - then[0], now[1] - then[1])
        after = self.map_pose()
        jump = 0.0 if before is None else math.hypot(after[0] - before[0], after[1] - before[1])
        self.last_jump = jump
        return jump

    def reset(self) -> None:
        """Forget everything (the odometry's driver restarted: its frame may have moved)."""
        self.__init__()
