"""Task definitions: observations in, the learner's state, reward and terminal condition out.

No simulator import: a task sees only what the topic contract carries (pose in metres, range
ring, wrench in N and N m), so the same object runs in the headless runner and in the ROS planner
on a real robot's messages. It never reads a world's private facts.

Rewards (the paper: "there would not be any significant reward except hitting the goal line",
and cells gather along walls and barriers):
- reaching the goal (maze: the pose inside the goal region; peg: the tip ``insert_depth`` below
  the surface) gives ``goal_reward`` and ends the trial;
- a blocked move costs ``bump_penalty``: headless, the pose moved less than half the commanded
  step in one world step; online, the move's motion primitive was blocked (``motion/``: the
  robot stood still over a window, or pushed against a contact). A wall, the barrier, the
  surface or a workspace limit. This is the only other non-zero reward; it is what makes
  accReward leave zero inside a cell, so codewords are appended along walls and barriers,
  where the paper's figures show them;
- every other step gives ``step_reward`` (0 by default: the discount alone favours short paths).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tdavq_ros.core.schema import build, check, setting

Obs = dict[str, np.ndarray]

#: Unit direction (x, y) of each action, per task kind (REP 103: x east/right, y north/up).
COMPASS = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))  # N, E, S, W
EIGHT = tuple((math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)) for k in range(8))
KINDS = ("maze", "peg")


@dataclass(frozen=True)
class TaskParams:
    """Parameters of a task (one declaration each); ``from_dict`` refuses unknown keys."""

    kind: str = setting("maze", "maze (pose only) or peg (pose and wrench)", choices=KINDS)
    unit: float = setting(0.5, "metres per world unit (the state's scale)", gt=0.0)
    step: float = setting(1.0, "units the robot moves per action (one decision)", gt=0.0)
    goal: tuple[float, ...] = setting(
        (10.0, 8.0, 12.0, 10.0), "maze: goal region [x0, y0, x1, y1], units"
    )
    insert_depth: float = setting(4.0, "peg: units below the surface that count as inserted",
                                  gt=0.0)  # fmt: skip
    goal_reward: float = setting(1.0, "reward for reaching the goal (ends the trial)")
    bump_penalty: float = setting(-0.5, "reward of a blocked move")
    step_reward: float = setting(0.0, "reward of every other move")
    force_scale: float = setting(5.0, "peg: N per metric unit of Fx, Fy", gt=0.0)
    torque_scale: float = setting(0.1, "peg: N m per metric unit of Mz", gt=0.0)
    #: Where the robot can physically be (maze: the map; peg: the workspace down to the hole's
    #: bottom). A pose beyond it by more than ``workspace_margin`` units is a glitch.
    workspace: tuple[float, ...] = setting(
        (), "where the robot can be, [x0, y0, x1, y1] units; poses beyond are rejected "
        "(empty: no check)",
    )  # fmt: skip
    workspace_margin: float = setting(
        1.0, "units of slack around task.workspace before a pose is rejected", ge=0.0
    )
    map: str = setting(
        "", "maze: a map_server map (map.yaml; relative to the task file) whose extent is the "
        "workspace when task.workspace is empty (the robot's room, as the sim's world: map)",
    )  # fmt: skip
    #: peg: the largest plausible |Fx|, |Fy| (N) and |Mz| (N m) of a real contact; beyond them
    #: a wrench is a sensor glitch.
    max_force: float = setting(0.0, "peg: |Fx|, |Fy| above this (N) are rejected (0 = off)",
                               ge=0.0)  # fmt: skip
    max_torque: float = setting(0.0, "peg: |Mz| above this (N m) is rejected (0 = off)",
                                ge=0.0)  # fmt: skip

    def __post_init__(self) -> None:
        check(self, "task.")
        if self.workspace and (
            len(self.workspace) != 4
            or not (self.workspace[2] > self.workspace[0] and self.workspace[3] > self.workspace[1])
        ):
            raise ValueError(
                f"task.workspace must be [x0, y0, x1, y1] with x1 > x0, y1 > y0, or empty: "
                f"{list(self.workspace)}"
            )
        if self.kind == "maze" and (
            len(self.goal) != 4 or not (self.goal[2] > self.goal[0] and self.goal[3] > self.goal[1])
        ):
            raise ValueError(
                f"task.goal must be [x0, y0, x1, y1] with x1 > x0, y1 > y0: {list(self.goal)}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskParams:
        return build(cls, d, "task parameter")


class Task:
    """State, reward and terminal rule of one task, computed from observations alone."""

    def __init__(self, params: TaskParams) -> None:
        self.params = params
        p = params
        if p.kind == "maze":
            self.needs = ("pose",)
            self.dim, self.n_actions, self.directions = 2, 4, COMPASS
            self.scale = (p.unit, p.unit)
        else:
            self.needs = ("pose", "wrench")
            self.dim, self.n_actions, self.directions = 5, 8, EIGHT
            self.scale = (p.unit, p.unit, p.force_scale, p.force_scale, p.torque_scale)
        self._goal_m = tuple(v * p.unit for v in p.goal)
        self._half_step_m2 = (0.5 * p.step * p.unit) ** 2
        self._insert_m = p.insert_depth * p.unit
        self._prev = (0.0, 0.0)
        workspace = p.workspace
        if not workspace and p.map and p.kind == "maze":
            from .maps import load_map

            workspace = tuple(v / p.unit for v in load_map(p.map).bounds)
        self.workspace = workspace  # units
        if workspace:
            m = p.workspace_margin
            x0, y0, x1, y1 = (v * p.unit for v in workspace)
            self._box = (x0 - m * p.unit, y0 - m * p.unit, x1 + m * p.unit, y1 + m * p.unit)
        else:
            self._box = None
        self._fmax, self._tmax = p.max_force, p.max_torque  # a maze never gets a wrench

    def reject(self, name: str, value: np.ndarray) -> str | None:
        """Why one input cannot come from a working robot (``"nan"``, ``"workspace"``,
        ``"wrench"``), or None. Never raises for a value of the right shape; the planner counts
        the reasons and gives the learner only what passes."""
        v = value.tolist()
        if not math.isfinite(sum(v)) and not all(map(math.isfinite, v)):
            return "nan"
        if name == "pose" and self._box is not None:
            x, y = v[0], v[1]
            b = self._box
            if not (b[0] <= x <= b[2] and b[1] <= y <= b[3]):
                return "workspace"
        elif name == "wrench":
            f, t = self._fmax, self._tmax
            if (f and (abs(v[0]) > f or abs(v[1]) > f)) or (t and abs(v[2]) > t):
                return "wrench"
        return None

    def state(self, obs: Obs) -> np.ndarray:
        """The learner's state vector in SI units (scaling is the learner's ``scale``)."""
        pose = obs["pose"]
        if self.params.kind == "maze":
            return np.array([float(pose[0]), float(pose[1])])
        w = obs["wrench"]
        return np.array([float(pose[0]), float(pose[1]), float(w[0]), float(w[1]), float(w[2])])

    def reset(self, obs: Obs) -> np.ndarray:
        """Start of a trial: remember the pose, return the first state."""
        self._prev = (float(obs["pose"][0]), float(obs["pose"][1]))
        return self.state(obs)

    def goal_reached(self, obs: Obs) -> bool:
        x, y = float(obs["pose"][0]), float(obs["pose"][1])
        if self.params.kind == "maze":
            g = self._goal_m
            return g[0] <= x <= g[2] and g[1] <= y <= g[3]
        return -y >= self._insert_m

    def step(self, obs: Obs, blocked: bool | None = None) -> tuple[np.ndarray, float, bool, bool]:
        """After an action: (state, reward, terminal, bumped). ``blocked``: the move's own
        verdict (the online session's motion primitive: blocked or timed out); None judges
        from the pose alone, as the headless runner does (moved less than half a step)."""
        x, y = float(obs["pose"][0]), float(obs["pose"][1])
        px, py = self._prev
        self._prev = (x, y)
        dx, dy = x - px, y - py  # products, not **: a huge finite input gives inf, never raises
        bumped = dx * dx + dy * dy < self._half_step_m2 if blocked is None else blocked
        p = self.params
        if self.goal_reached(obs):
            return self.state(obs), p.goal_reward, True, bumped
        return self.state(obs), (p.bump_penalty if bumped else p.step_reward), False, bumped

    def peg_rule(self) -> tuple[float, float, float, float, float]:
        """What ``step`` judges a peg move by, for the compiled fast path (``tdavq_ros.fast``):
        (half a step squared, m^2; the insertion depth, m; the goal's, a bump's and any other
        move's reward)."""
        p = self.params
        return self._half_step_m2, self._insert_m, p.goal_reward, p.bump_penalty, p.step_reward

    def command(self, action: int) -> tuple[float, float]:
        """The unit direction (x, y) of an action, for cmd_vel."""
        return self.directions[action]
