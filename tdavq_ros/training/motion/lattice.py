"""The lattice a trial's moves end on, and the learner's state on it (ROS-free).

A lattice of task steps is its origin and its step: its points lie at ``origin + step * (i +
1/2)`` on each axis, as the worlds place their cells' centres (the mazes from (0, 0), a map
from its origin), so a point computed here is the very float a world computes. A lattice move
ends on the point nearest to one step on (``move.lattice_target``).

Which lattice a trial's moves end on (``OnlineSession``): the task's own, anchored at its
workspace's corner (the map's origin), when the trial starts within ``ANCHOR_TOL`` steps of one
of its points: then the states a robot sees are those a headless run on the same map learnt
from, to the last bit, and a policy trained headless is read at the states it was trained
at; else the last trial's, when it starts near one of its points; else one through the
trial's first pose (a homing routine, a person who put the robot down elsewhere). Trial after
trial on one lattice, the learner's states repeat exactly, so a tie between two codewords is
broken the same way every time: a lattice anchored at each trial's start, a few millimetres
off the last, broke such ties one way in one trial and the other in the next (two-cell
loops on a robot with a laser; docs/robot.md). With ``lattice_state``, the learner's state after
a move is the lattice point nearest the pose (``snap``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

#: a trial that starts within this many steps of a point of a lattice keeps it
ANCHOR_TOL = 0.25


class Lattice(NamedTuple):
    """Points at ``(ox + step (i + 1/2), oy + step (j + 1/2))`` (m)."""

    ox: float
    oy: float
    step: float

    @classmethod
    def through(cls, point: Any, step: float) -> Lattice:
        """The lattice one of whose points is ``point``."""
        return cls(float(point[0]) - 0.5 * step, float(point[1]) - 0.5 * step, step)

    def nearest(self, x: float, y: float) -> tuple[float, float]:
        """The lattice point nearest (x, y)."""
        s = self.step
        i = round((x - self.ox) / s - 0.5)
        j = round((y - self.oy) / s - 0.5)
        return self.ox + s * (i + 0.5), self.oy + s * (j + 0.5)

    def near(self, pose: Any, tol: float = ANCHOR_TOL) -> bool:
        """``pose`` lies within ``tol`` steps (on each axis) of one of the points."""
        x, y = self.nearest(float(pose[0]), float(pose[1]))
        return (
            abs(x - float(pose[0])) <= tol * self.step
            and abs(y - float(pose[1])) <= tol * self.step
        )


def snap(pose: Any, lattice: Lattice) -> Any:
    """``pose`` with its position at the nearest lattice point (a copy; the pose itself when
    it lies within 1e-9 m of it, as on the ideal sim, whose numbers then stay exactly the
    headless run's)."""
    x, y = lattice.nearest(float(pose[0]), float(pose[1]))
    if abs(x - pose[0]) <= 1e-9 and abs(y - pose[1]) <= 1e-9:
        return pose
    out = pose.copy()
    out[0], out[1] = x, y
    return out


def on_lattice(pose: Any, lattice: Lattice | None, tol: float = ANCHOR_TOL) -> bool:
    return lattice is not None and lattice.near(pose, tol)
