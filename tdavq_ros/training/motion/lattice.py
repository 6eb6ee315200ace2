"""The lattice a trial's moves end on, and the learner's state on it (ROS-free).

A lattice move ends on the point of the trial's lattice of task steps nearest to one step on
(``move.lattice_target``). The lattice is anchored at the first trial's first pose and kept
while later trials start within ``ANCHOR_TOL`` steps of one of its points (trial after trial
the learner's states then repeat exactly, so a tie between two codewords is broken the same way
each time); a trial that starts elsewhere (a homing routine, a person) starts a lattice of its
own. With ``lattice_state``, the learner's state after a move is the lattice point nearest the
pose (``snap``): a base that stops short of its points or coasts past them sees the ideal sim's
states.
"""

from __future__ import annotations

import math
from typing import Any

#: a trial that starts within this many steps of a point of the last trial's lattice keeps it
ANCHOR_TOL = 0.25


def on_lattice(pose: Any, anchor: Any, step: float, tol: float = ANCHOR_TOL) -> bool:
    """``pose`` lies within ``tol`` steps (on each axis) of a point of the lattice of
    ``step`` metres anchored at ``anchor``."""
    return all(
        abs(math.remainder(float(pose[i]) - float(anchor[i]), step)) <= tol * step for i in (0, 1)
    )


def snap(pose: Any, anchor: Any, step: float) -> Any:
    """``pose`` with its position at the nearest point of the lattice of ``step`` anchored at
    ``anchor`` (a copy; the pose itself when it lies within 1e-9 m of it, as on the ideal
    sim, whose numbers then stay exactly the headless run's)."""
    ax, ay = float(anchor[0]), float(anchor[1])
    x = ax + step * round((float(pose[0]) - ax) / step)
    y = ay + step * round((float(pose[1]) - ay) / step)
    if abs(x - pose[0]) <= 1e-9 and abs(y - pose[1]) <= 1e-9:
        return pose
    out = pose.copy()
    out[0], out[1] = x, y
    return out
