"""The planner's own settings: one declaration each (``schema.setting``).

These are the ``tdavq_planner`` node's parameters besides the task file's groups (``task.*``,
``learner.*``, ``run.*``, ``grid.*``, ``tiles.*``: ``run_config.GROUPS``). The online session
reads them; the node declares them as ROS parameters from this class (descriptions, ranges,
read-only unless ``runtime``); ``tdavq train`` takes ``--seed`` and ``--save-every`` from here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from tdavq_ros.core.schema import build, check, setting

RESET_MODES = ("service", "operator", "none")
#: rclpy executors a node can spin on (nodes/ros_io.make_executor)
EXECUTORS = ("events", "single")
POSE_TYPES = ("pose", "odometry", "pose_with_covariance")
MOVE_TARGETS = ("auto", "lattice", "step")
#: how the base takes a velocity (training/motion/): any planar direction, or linear.x and
#: angular.z only (turn in place, then drive)
DRIVES = ("holonomic", "differential")
#: what a relocalisation does to the eligibility traces (map_pose)
RELOCATION_TRACES = ("clear", "keep")


@dataclass(frozen=True)
class PlannerSettings:
    """The ``tdavq_planner`` node's parameters (besides the task file's groups)."""

    # -- what to run --------------------------------------------------------------------------
    task_file: str = setting(
        "", "task parameter file (config/*.yaml) whose planner section gives the defaults; "
        "empty = the installed open_maze.yaml",
    )  # fmt: skip
    seed: int = setting(0, "learner random seed", ge=0, le=2**31 - 1, cli="--seed")
    max_trials: int = setting(
        0, "stop after this many trials of this run, counted from where it began (0, or a "
        "checkpoint's trial: a policy trained elsewhere goes on learning on the robot; 0 = "
        "run.trials; -1 = never)", ge=-1, le=10**9, runtime=True,
    )  # fmt: skip
    epsilon: float = setting(
        -1.0, "exploration for this run: -1 = the learner's schedule (from the checkpoint's "
        "trial on, its end value for a policy trained to its end); 0..1 = this epsilon, "
        "constant (fine-tuning on the robot)", ge=-1.0, le=1.0,
    )  # fmt: skip
    evaluate: bool = setting(
        False, "evaluation: greedy (epsilon 0) and nothing learnt (no TD update, no new or "
        "merged cell): a policy you do not want changed is driven and its trials logged",
    )  # fmt: skip
    exit_when_done: bool = setting(False, "shut the node down after max_trials (scripts)")
    autostart: bool = setting(
        True, "configure and activate at start (false: wait for a lifecycle manager)"
    )
    lockstep: bool = setting(
        False, "lock-step with the project's sim (mode: lockstep): one control tick per "
        "period's observation, the sim waiting for each answer; needs use_sim_time. With "
        "use_sim_time alone (Gazebo, the sim's mode: freerun) the timers and timeouts run on "
        "the ROS clock at control_rate of simulated time",
    )  # fmt: skip
    executor: str = setting(
        "events", "events (rclpy's EventsExecutor: dispatch in C++) or single (rclpy's "
        "SingleThreadedExecutor)", choices=EXECUTORS, cli="--executor",
    )  # fmt: skip
    # -- commands and motion ------------------------------------------------------------------
    control_rate: float = setting(
        10.0,
        "Hz: velocity commands are published at this rate (a decision is made when a move ends)",
        ge=0.1,
        le=10000.0,
    )
    speed: float = setting(
        0.0, "m/s along the action's direction while its move runs (0 = one task step per "
        "control period)",
        ge=0.0, le=100.0, runtime=True,
    )  # fmt: skip
    max_speed: float = setting(
        0.0, "m/s: every command is clamped to this speed (0 = no clamp; set it on a robot)",
        ge=0.0, le=100.0, runtime=True,
    )  # fmt: skip
    accel: float = setting(
        0.0, "m/s^2: the command ramps towards each move's velocity at this rate (0 = at once); "
        "stops are never ramped", ge=0.0, le=1e6, runtime=True,
    )  # fmt: skip
    approach_velocity_scaling_dist: float = setting(
        0.0, "m: within this of a move's end the speed falls in proportion to the distance "
        "left, so a base arrives slowly instead of coasting past (0 = off; Nav2 RPP's name)",
        ge=0.0, le=100.0, runtime=True,
    )  # fmt: skip
    min_approach_linear_velocity: float = setting(
        0.05, "m/s: the least speed of an approach (Nav2 RPP's name and default)", gt=0.0,
        le=100.0, runtime=True,
    )  # fmt: skip
    move_target: str = setting(
        "auto", "where a move ends: step (one task step from where it began), lattice (the "
        "point of the lattice of task steps nearest to one step on, so a base that coasts past "
        "or stops short does not drift off it: the task's lattice from its workspace's corner, "
        "as the worlds and maps lay theirs, else the trial's first pose's; compass tasks) or "
        "auto (lattice on a maze, step on the peg). The ideal sim moves whole steps: the same "
        "moves either way", choices=MOVE_TARGETS, runtime=True,
    )  # fmt: skip
    lattice_state: bool = setting(
        True, "lattice moves: the learner's state after a move is the lattice point nearest "
        "the pose, not the pose itself, so a base that stops short of its lattice points or "
        "coasts past sees the states the ideal sim's learner sees (false: the pose as "
        "measured)", runtime=True,
    )  # fmt: skip
    reach: float = setting(
        0.9, "a move is complete (reached) once the robot has gone this fraction of a task "
        "step along its direction", gt=0.0, le=1.0, runtime=True,
    )  # fmt: skip
    min_progress: float = setting(
        0.1, "a move is blocked (a bump) when the robot moved less than this fraction of a step "
        "over stall_time (its speed fitted over every pose in that window)", gt=0.0, lt=1.0,
        runtime=True,
    )  # fmt: skip
    stall_time: float = setting(
        0.0, "s: the window over which a move's progress is judged (0 = 3 move times; a move "
        "time is one task step at the commanded speed)", ge=0.0, le=3600.0, runtime=True,
    )  # fmt: skip
    halt_time: float = setting(
        0.5, "s: a move that got going (at half its commanded speed) and then, over this "
        "window, went slower than min_progress of its command has run into something: "
        "blocked in about this long after a contact, not stall_time (0 = off; give it three "
        "pose periods at least)", ge=0.0, le=3600.0, runtime=True,
    )  # fmt: skip
    step_timeout: float = setting(
        0.0, "s: a move not complete after this ends as blocked, counted as timed out "
        "(0 = 10 move times)", ge=0.0, le=3600.0, runtime=True,
    )  # fmt: skip
    contact_force: float = setting(
        0.0, "N: a wrench against the direction of motion above this ends a move as blocked "
        "at once (peg; 0 = off)", ge=0.0, le=1e6, runtime=True,
    )  # fmt: skip
    stamped: bool = setting(True, "publish geometry_msgs/TwistStamped (false: plain Twist)")
    # -- a differential or skid-steer base (drive: differential; names as Nav2's Regulated
    # Pure Pursuit controller has them) -------------------------------------------------------
    drive: str = setting(
        "holonomic", "holonomic: commands are a planar velocity (linear.x, linear.y) in frame_id "
        "along the action's direction; differential: linear.x and angular.z only, in base_frame "
        "(each move turns in place towards the action's heading, then drives; mazes only)",
        choices=DRIVES,
    )  # fmt: skip
    base_frame: str = setting(
        "base_link", "drive: differential: the frame of the commands (TwistStamped's header)"
    )
    rotate_to_heading_angular_vel: float = setting(
        1.8, "rad/s: drive: differential: the turn in place's angular speed, and the most "
        "angular.z any command carries (Nav2 RPP's name and default)", gt=0.0, le=100.0,
        runtime=True,
    )  # fmt: skip
    max_angular_accel: float = setting(
        3.2, "rad/s^2: drive: differential: angular.z ramps at most this fast, and a turn slows "
        "down so as to stop at the heading (0 = at once; Nav2 RPP's name and default)",
        ge=0.0, le=1e6, runtime=True,
    )  # fmt: skip
    rotate_to_heading_min_angle: float = setting(
        0.1, "rad: drive: differential: a move turns in place while its heading error exceeds "
        "this, then drives with a heading correction (Nav2 RPP's name; its default 0.785 suits "
        "a path, a one-step move needs less)", gt=0.0, le=3.1416, runtime=True,
    )  # fmt: skip
    allow_reversing: bool = setting(
        False, "drive: differential: a move whose heading lies behind the robot (more than 90 "
        "degrees off) drives backwards instead of turning round (Nav2 RPP's name)",
        runtime=True,
    )  # fmt: skip
    # -- stopping before a wall (a scanner on `range`) -----------------------------------------
    stop_distance: float = setting(
        0.0, "m: with a sensor_msgs/LaserScan on `range`, a move ends as blocked (an obstacle, "
        "the task's bump) when a return in its path is this close to the scanner; the robot's "
        "radius included (0 = off: no scan is subscribed, a bump is a stall against the wall)",
        ge=0.0, le=100.0, runtime=True,
    )  # fmt: skip
    robot_radius: float = setting(
        0.15, "m: a scan return counts as in a move's path when it lies within this of the "
        "line of travel (Nav2 costmap's name)", ge=0.0, le=100.0, runtime=True,
    )  # fmt: skip
    # -- inputs -------------------------------------------------------------------------------
    pose_type: str = setting(
        "pose", "pose: geometry_msgs/PoseStamped on `pose`; odometry: nav_msgs/Odometry on "
        "`pose` (remap it to your base's odom topic); pose_with_covariance: "
        "geometry_msgs/PoseWithCovarianceStamped (AMCL's amcl_pose)", choices=POSE_TYPES,
    )  # fmt: skip
    max_pose_std: float = setting(
        0.0, "m: pose_type: pose_with_covariance: a pose whose position standard deviation "
        "(the larger axis of its x-y covariance) exceeds this is rejected as uncertain: a "
        "robot that is lost is not a state (0 = off)", ge=0.0, le=1e6, runtime=True,
    )  # fmt: skip
    frame_id: str = setting("map", "frame the pose/wrench must be in (others are rejected)")
    # -- a localiser that speaks only on motion (AMCL) ------------------------------------------
    map_pose: bool = setting(
        False, "the pose is the localiser's last geometry_msgs/PoseWithCovarianceStamped on "
        "`map_pose` (AMCL's amcl_pose: latched, then only after the robot moved; in frame_id) "
        "composed with the odometry on `pose` (in odom_frame) since its stamp, as TF's "
        "map -> odom gives it, at the odometry's rate (mazes, real or sim time)",
    )  # fmt: skip
    odom_frame: str = setting("odom", "map_pose: the frame the odometry on `pose` must be in")
    relocalization_jump: float = setting(
        0.15, "m: map_pose: a localiser pose that moves the pose now by more than this ends "
        "the running move and nothing is learnt from the jump (smaller ones correct it in "
        "place)", gt=0.0, le=1e6, runtime=True,
    )  # fmt: skip
    relocation_traces: str = setting(
        "clear", "map_pose: a relocalisation clears the learner's eligibility traces (clear: "
        "the chain of transitions is taken as broken there) or keeps them (keep: the robot's "
        "path went on unbroken, only its estimate jumped, so the cells before the jump share "
        "the credit of what follows)",
        choices=RELOCATION_TRACES, runtime=True,
    )  # fmt: skip
    map_pose_travel: float = setting(
        1.0, "m: map_pose: the odometry may carry the pose this far past the localiser's last "
        "pose; beyond, the localiser is taken to be gone and the robot stops (AMCL speaks "
        "every 0.25 m of motion by default)", gt=0.0, le=1e6, runtime=True,
    )  # fmt: skip
    input_depth: int = setting(
        5, "queue depth of each input subscription in real time (best-effort sensor QoS; "
        "/diagnostics counts what arrives)", ge=1, le=10000,
    )  # fmt: skip
    input_timeout: float = setting(
        1.0, "s of silence on a needed input before stopping (the running trial is aborted; "
        "wall clock, or sim time with use_sim_time and no lockstep; lock-step: counted from "
        "the planner's last answer)", ge=0.001, le=3600.0,
        runtime=True,
    )  # fmt: skip
    stale_after: float = setting(
        0.0, "s: reject messages whose stamp is older than this (0 = off)", ge=0.0, le=3600.0,
        runtime=True,
    )  # fmt: skip
    max_future: float = setting(
        1.0, "s: reject messages stamped further ahead of the node's clock than this "
        "(0 = off)", ge=0.0, le=3600.0, runtime=True,
    )  # fmt: skip
    # -- between trials -----------------------------------------------------------------------
    reset_mode: str = setting(
        "service", "between trials: service (call reset_service), operator (wait for "
        "~/continue from a person who put the robot back) or none (the next trial starts "
        "where the robot is)", choices=RESET_MODES,
    )  # fmt: skip
    reset_service: str = setting("/tdavq_sim/reset", "std_srvs/Trigger called between trials")
    reset_timeout: float = setting(
        5.0, "s to wait for the reset service's answer before retrying (with back-off; sim "
        "time with use_sim_time and no lockstep)",
        ge=0.01, le=3600.0, runtime=True,
    )  # fmt: skip
    # -- what is kept -------------------------------------------------------------------------
    checkpoint: str = setting("", "learner checkpoint (.npz) to start from (a new trial log)")
    save_path: str = setting(
        "tdavq_checkpoint.npz", "checkpoint written every save_every trials, by ~/save and at "
        "the end; the trial log is <save_path without .npz>.trials.csv beside it",
    )  # fmt: skip
    save_every: int = setting(
        1, "write the checkpoint every N trials (0 = only at the end; 1: a kill loses at most "
        "the trial in progress)", ge=0, le=10**9, runtime=True, cli="--save-every",
    )  # fmt: skip
    resume: bool = setting(
        False, "continue from save_path and its trial log if they exist (trial numbers, "
        "epsilon, merges and the log carry on)",
    )  # fmt: skip
    snapshot_every: int = setting(
        1, "publish ~/snapshot and ~/codebook every N trials", ge=1, le=10**9, runtime=True
    )

    def __post_init__(self) -> None:
        check(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlannerSettings:
        return build(cls, d, "parameter")

    def replace(self, **changes: Any) -> PlannerSettings:
        return dataclasses.replace(self, **changes)


def trial_budget(max_trials: int, run_trials: int) -> int | None:
    """The trainer's budget for ``max_trials``: 0 = the task file's ``run.trials``, -1 = no
    limit (None)."""
    if max_trials == -1:
        return None
    return run_trials if max_trials == 0 else max_trials
