"""Moves: each action executed as a motion primitive, so a decision is one completed step of
motion, not one control tick (ROS-free; the online session holds the running move).

At every control tick the move commands its velocity (clamped by ``max_speed``; ``accel``
ramps it) until one of:

- **reached**: the robot has gone ``reach`` of a task step along the move's direction;
- **blocked**: over the last ``stall_time`` the robot made no progress: its speed along the
  move's direction (either way), estimated by least squares over every pose in that window,
  stayed below ``min_progress`` steps per window. One noisy reading decides nothing, a robot
  still moving the other way (lag, the last move's momentum, a late command) is not blocked:
  it is moving; and one sliding along a wall it pushes into is blocked: it moves, but not on.
  Between the two thresholds (moving, not yet there) the move goes on: a hysteresis band;
- **timeout**: ``step_timeout`` has passed (treated as blocked, counted apart);
- **blocked** at once (the peg) when the wrench pushes against the direction of motion harder
  than ``contact_force``;
- **obstacle** (with a scan, ``stop_distance`` > 0): a return in the move's path is within
  ``stop_distance`` of the scanner; treated as blocked, so the robot stops before the wall it
  would otherwise have to touch to learn of it (``scan.py``).

A **holonomic** base (``drive: holonomic``) takes the planar velocity along the action's
direction. A **differential** base takes ``linear.x`` and ``angular.z`` only
(``differential.py``): the move first turns in place towards the action's heading, and a turn
that makes no progress over its window ends as **turn_blocked** (treated as blocked); then it
drives as above, steering along the move's line.

Only then does the trainer get one observation and learn one Fig. 3 step. A blocked move is the
task's bump. On the ideal sim (one full step per world step, or none against a wall) every
reached move takes one period and a blocked one ``stall_time``, during which the pose does not
change, so the learner sees exactly the headless run's observations.

A pose is ``[x, y, ...]`` in metres; a differential move reads the yaw (rad, REP 103) from
``pose[2]``. Commands are ``(linear.x, linear.y, angular.z)``: the planar velocity in the pose's
frame for a holonomic base, forward speed and turn rate in the base's frame for a differential.
"""

from .differential import DiffMove
from .lattice import ANCHOR_TOL, Lattice, on_lattice, snap
from .move import (
    BLOCKED,
    DIFFERENTIAL,
    HOLONOMIC,
    MOTION_SETTINGS,
    OBSTACLE,
    OUTCOMES,
    REACHED,
    RELOCALIZED,
    STOP,
    TIMEOUT,
    TURN_BLOCKED,
    Cmd,
    Fit,
    Move,
    MoveLimits,
    lattice_target,
    ramped,
    ramped_turn,
)
from .poses import Localizer, PoseHistory, compose, invert, wrap
from .running import Decision, Motion
from .scan import Scan

__all__ = [
    "ANCHOR_TOL",
    "BLOCKED",
    "DIFFERENTIAL",
    "HOLONOMIC",
    "MOTION_SETTINGS",
    "OBSTACLE",
    "OUTCOMES",
    "REACHED",
    "RELOCALIZED",
    "STOP",
    "TIMEOUT",
    "TURN_BLOCKED",
    "Cmd",
    "Decision",
    "DiffMove",
    "Fit",
    "Lattice",
    "Localizer",
    "Motion",
    "Move",
    "MoveLimits",
    "PoseHistory",
    "Scan",
    "compose",
    "invert",
    "lattice_target",
    "on_lattice",
    "ramped",
    "ramped_turn",
    "snap",
    "wrap",
]  # fmt: skip
