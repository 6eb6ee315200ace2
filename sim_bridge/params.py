"""World parameters: read from the ``tdavq_sim`` section of a task's ROS parameter file.

The files in ``config/`` are in ROS's own format (``node: ros__parameters: {...}``) so that the sim
node, the planner and the headless runner share one source of truth. ROS parameters cannot hold
nested lists, so rectangles are flat lists ``[x0, y0, x1, y1, x0, y0, ...]`` in world units.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tdavq_ros.core.schema import build, check, setting, specs
from tdavq_ros.training.run_config import read_params as read_section
from tdavq_ros.training.settings import EXECUTORS

SIM_NODE = "tdavq_sim"
WORLDS = ("open_maze", "critical_maze", "peg_in_hole", "map")
#: what a map's unknown cells are (``map_unknown``)
UNKNOWN_CELLS = ("wall", "free")
MODES = ("realtime", "lockstep", "freerun")
DYNAMICS = ("ideal", "realistic")
BASES = ("holonomic", "differential")
POSE_TYPES = ("pose", "odometry")


def rects(flat: list[float], name: str) -> list[tuple[float, float, float, float]]:
    """Split a flat list into (x0, y0, x1, y1) rectangles, checking each one."""
    if len(flat) % 4:
        raise ValueError(f"{name} must hold groups of 4 numbers (x0, y0, x1, y1), got {len(flat)}")
    out = []
    for i in range(0, len(flat), 4):
        x0, y0, x1, y1 = (float(v) for v in flat[i : i + 4])
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"{name}[{i // 4}] = {[x0, y0, x1, y1]} must have x1 > x0 and y1 > y0")
        out.append((x0, y0, x1, y1))
    return out


@dataclass(frozen=True)
class SimSettings:
    """The ``tdavq_sim`` node's own parameters (besides the world's)."""

    task_file: str = setting(
        "", "task parameter file whose tdavq_sim section describes the world; empty = the "
        "installed open_maze.yaml",
    )  # fmt: skip
    mode: str = setting(
        "realtime", "realtime (wall-clock steps), lockstep (the sim owns time: /clock, a step "
        "per answered period) or freerun (/clock at rtf times real time, never waiting for a "
        "command, as Gazebo runs)", choices=MODES,
    )  # fmt: skip
    rtf: float = setting(
        1.0, "freerun: the real-time factor: simulated seconds per wall second", gt=0.0,
        le=1000.0,
    )  # fmt: skip
    rate: float = setting(
        10.0, "world steps per second (lockstep: the clock advances 1/rate per step)", ge=0.1,
        le=10000.0,
    )  # fmt: skip
    cmd_timeout: float = setting(
        0.5, "s: a command older than this is ignored (the robot stops)", ge=0.0, le=3600.0
    )
    idle_republish: float = setting(
        0.05, "lockstep: until a planner answers, publish the current period again after this "
        "many wall seconds without a command (the clock holds)", ge=0.001, le=60.0,
    )  # fmt: skip
    cmd_wait: float = setting(
        5.0, "lockstep: once a planner answers, wait this long (wall s) for its next command "
        "before one period passes without it (a late planner: counted and logged)", ge=0.001,
        le=3600.0,
    )  # fmt: skip
    stamped: bool = setting(True, "expect geometry_msgs/TwistStamped on cmd_vel (false: Twist)")
    frame_id: str = setting("map", "frame of the published pose and wrench")
    pose_type: str = setting(
        "pose", "pose: geometry_msgs/PoseStamped on `pose`; odometry: nav_msgs/Odometry (the "
        "base's velocity in its twist)", choices=POSE_TYPES,
    )  # fmt: skip
    executor: str = setting("events", "events or single (as the planner's)", choices=EXECUTORS)
    # -- a real base's motion (dynamics: realistic) --------------------------------------------
    base: str = setting(
        "holonomic", "realistic: holonomic (follows linear.x, linear.y) or differential (a "
        "unicycle: follows linear.x and angular.z, ignores linear.y; mazes)", choices=BASES,
    )  # fmt: skip
    dynamics: str = setting(
        "ideal", "ideal (one full task step per world step in the commanded direction) or "
        "realistic (a base that follows velocity commands with the limits below)",
        choices=DYNAMICS,
    )  # fmt: skip
    tau: float = setting(0.0, "realistic: s, first-order lag of the velocity", ge=0.0, le=60.0)
    max_accel: float = setting(
        0.0, "realistic: m/s^2, acceleration limit (0 = none)", ge=0.0, le=1e6
    )
    speed_limit: float = setting(0.0, "realistic: m/s, speed limit (0 = none)", ge=0.0, le=1e3)
    max_angular_accel: float = setting(
        0.0, "realistic, differential: rad/s^2, angular acceleration limit (0 = none)", ge=0.0,
        le=1e6,
    )  # fmt: skip
    angular_speed_limit: float = setting(
        0.0, "realistic, differential: rad/s, turn rate limit (0 = none)", ge=0.0, le=1e3
    )
    slip_noise: float = setting(
        0.0, "realistic, differential: relative standard deviation of the wheels' slip, drawn "
        "each period: the base moves and turns by (1 + e) times what its encoders count, so "
        "its odometry drifts", ge=0.0, le=1.0,
    )  # fmt: skip
    yaw_noise: float = setting(
        0.0, "realistic, differential: rad, standard deviation of the reported yaw", ge=0.0,
        le=3.2,
    )  # fmt: skip
    latency: float = setting(
        0.0, "realistic: s from a command's arrival to its effect", ge=0.0, le=60.0
    )
    pose_noise: float = setting(
        0.0, "realistic: m, standard deviation of the reported pose on each axis", ge=0.0, le=10.0
    )
    odom_rate: float = setting(
        0.0, "realistic: Hz of the reported pose, on its own timer (0 = with every step; "
        "lockstep: the latest sample is held between samples)", ge=0.0, le=10000.0,
    )  # fmt: skip
    clock_offset: float = setting(
        0.0, "realistic, realtime: s, how far the base's clock (its stamps) runs ahead of the "
        "node's", ge=-3600.0, le=3600.0,
    )  # fmt: skip
    substeps: int = setting(
        10, "realistic: integration steps per period (maze; the peg steps its physics dt)",
        ge=1, le=1000,
    )  # fmt: skip
    seed: int = setting(
        0, "seed of the first reset (later resets continue the same random stream)", ge=0,
        le=2**31 - 1,
    )  # fmt: skip

    def __post_init__(self) -> None:
        check(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimSettings:
        return build(cls, d, "parameter")


@dataclass(frozen=True)
class WorldParams:
    """Every parameter of the worlds (the ``tdavq_sim`` section's world keys), declared once."""

    world: str = setting("open_maze", "which world", choices=WORLDS)
    unit: float = setting(0.1, "metres per world unit", gt=0.0)
    max_steps: int = setting(1000, "headless truncation (steps); the sim node never truncates",
                             ge=1)  # fmt: skip
    # mazes
    size: tuple[float, ...] = setting((12.0, 10.0), "maze: width, height (units)", gt=0.0)
    walls: tuple[float, ...] = setting((), "maze: walls, x0, y0, x1, y1 per wall (units)")
    goal: tuple[float, ...] = setting((10.0, 8.0, 12.0, 10.0), "maze: goal [x0, y0, x1, y1]")
    start: tuple[float, ...] = setting(
        (0.0, 0.0, 12.0, 10.0), "maze: starts are free lattice points in [x0, y0, x1, y1]"
    )
    barrier_y: float = setting(-1.0, "critical maze: the barrier's lower edge (< 0: none)")
    barrier_thickness: float = setting(1.0, "critical maze: barrier thickness", gt=0.0)
    opening: tuple[float, ...] = setting((), "critical maze: the opening [x0, x1]")
    robot_radius: float = setting(0.25, "maze: the robot's radius (units)", ge=0.0)
    map: str = setting(
        "", "world: map: a map_server map (map.yaml over a PGM or PNG; relative to the task "
        "file) whose occupied cells are the walls; its units are its metres (unit: 1.0), "
        "goal, start and robot_radius are in metres and step is the lattice step",
    )  # fmt: skip
    map_unknown: str = setting(
        "wall", "world: map: the map's unknown cells are walls (a robot must not go where the "
        "map does not know) or free", choices=UNKNOWN_CELLS,
    )  # fmt: skip
    step: float = setting(1.0, "units moved per action", gt=0.0)
    n_beams: int = setting(16, "maze: range beams over 360 degrees", ge=0)
    beam_range: float = setting(10.0, "maze: beam range (units)", gt=0.0)
    # peg-in-hole
    workspace: tuple[float, ...] = setting((64.0, 30.0), "peg: workspace width, height", gt=0.0)
    peg_size: tuple[float, ...] = setting((4.0, 8.0), "peg: width, length", gt=0.0)
    hole_width: float = setting(4.0, "peg: hole width (without clearance)", gt=0.0)
    clearance: float = setting(0.2, "peg: extra hole width", ge=0.0)
    hole_x: float = setting(32.0, "peg: the hole's centre")
    hole_depth: float = setting(8.0, "peg: hole depth", gt=0.0)
    hole_chamfer: float = setting(1.0, "peg: chamfer of the hole's edges", ge=0.0)
    insert_depth: float = setting(4.0, "peg: depth that counts as inserted", gt=0.0)
    peg_start: tuple[float, ...] = setting(
        (2.0, 2.0, 62.0, 22.0), "peg: the tip's start region [x0, y0, x1, y1]"
    )
    max_force: float = setting(
        20.0, "peg: N, the arm's push when blocked (sets the peg's effective mass)", gt=0.0
    )
    friction: float = setting(
        0.01, "peg: Coulomb friction coefficient of the peg on the surface and the hole", ge=0.0
    )
    dt: float = setting(0.01, "peg: s per physics step (one per action)", gt=0.0)

    def __post_init__(self) -> None:
        check(self)
        for name in ("size", "workspace", "peg_size"):
            if len(getattr(self, name)) != 2:
                raise ValueError(f"{name} must be 2 positive numbers, got {getattr(self, name)}")
        if self.world == "map" and (not self.map or self.unit != 1.0):
            raise ValueError(
                "world: map needs map: <a map_server yaml file> and unit: 1.0 (a map's units "
                f"are its metres), got map {self.map!r}, unit {self.unit}"
            )

    def to_dict(self) -> dict[str, Any]:
        """Every field by name (what ``from_dict`` takes back)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> WorldParams:
        return build(cls, d, "world parameter")

    def resolved(self, task_file: str | Path) -> WorldParams:
        """A map path relative to the task file made absolute (its folder's)."""
        if not self.map or Path(self.map).is_absolute():
            return self
        return dataclasses.replace(self, map=str(Path(task_file).resolve().parent / self.map))

    @classmethod
    def from_file(cls, path: str | Path) -> WorldParams:
        """The world keys of a task file's ``tdavq_sim`` section (its node settings skipped)."""
        try:
            values = read_section(path, SIM_NODE)
            node_keys = set(specs(SimSettings))
            p = cls.from_dict({k: v for k, v in values.items() if k not in node_keys})
            return p.resolved(path)
        except ValueError as e:
            if str(path) in str(e):
                raise
            raise ValueError(f"{path}: {e}") from None
