"""The planner's parameters: its own (``NODE_PARAMS``) and every key of the task file.

Each one is declared with a description (and a range for numbers); the task-file groups
(``task.*``, ``learner.*``, ``run.*``, ``grid.*``) are validated by ``RunConfig.from_params``,
which names the bad key. An unknown parameter name stops the node with its name.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterType

from tdavq_ros.core import LearnerConfig
from tdavq_ros.core.config import CHOICES
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.run_config import RunConfig, config_dir, read_params
from tdavq_ros.training.tasks import TaskParams

RESET_MODES = ("service", "operator", "none")
LOOPS = ("timer", "thread")

#: Node-level parameters: name -> (default, description, lo, hi)
NODE_PARAMS: dict[str, tuple[Any, str, float | None, float | None]] = {
    "task_file": (
        "",
        "task parameter file (config/*.yaml) whose planner section gives the "
        "defaults; empty = the installed open_maze.yaml",
        None,
        None,
    ),
    "control_rate": (10.0, "control loop rate (Hz): one learner step per tick", 0.1, 10000.0),
    "control_loop": (
        "timer",
        "real time: timer (an executor timer; the faster measured here) or thread (its own "
        "thread with absolute deadlines; the executor only receives); README: Speed",
        None,
        None,
    ),
    "speed": (0.0, "commanded speed (m/s); 0 = one task step per control period", 0.0, 100.0),
    "fresh_only": (
        True,
        "real time: step the learner only on a new complete observation; a tick without one "
        "holds the last command (false: step on every tick, as before)",
        None,
        None,
    ),
    "max_speed": (
        0.0,
        "m/s: every command is clamped to this speed (0 = no clamp; set it on a robot)",
        0.0,
        100.0,
    ),
    "stamped": (True, "publish geometry_msgs/TwistStamped (false: plain Twist)", None, None),
    "pose_type": (
        "pose",
        "pose: geometry_msgs/PoseStamped on `pose`; odometry: nav_msgs/Odometry on `pose` "
        "(remap it to your base's odom topic)",
        None,
        None,
    ),
    "autostart": (
        True,
        "configure and activate at start (false: wait for a lifecycle manager)",
        None,
        None,
    ),
    "frame_id": ("map", "frame the pose/wrench must be in (others are rejected)", None, None),
    "input_timeout": (
        1.0,
        "s (wall clock) of silence on a needed input before stopping (the running trial is "
        "aborted)",
        0.001,
        3600.0,
    ),
    "stale_after": (
        0.0,
        "s: reject messages whose stamp is older than this (0 = off)",
        0.0,
        3600.0,
    ),
    "max_future": (
        1.0,
        "s: reject messages stamped further ahead of the node's clock than this (0 = off)",
        0.0,
        3600.0,
    ),
    "reset_mode": (
        "service",
        "between trials: service (call reset_service), operator (wait for ~/continue from a "
        "person who put the robot back) or none (the next trial starts where the robot is)",
        None,
        None,
    ),
    "reset_service": ("/tdavq_sim/reset", "std_srvs/Trigger called between trials", None, None),
    "reset_timeout": (
        5.0,
        "s to wait for the reset service's answer before retrying (with back-off)",
        0.01,
        3600.0,
    ),
    "checkpoint": ("", "learner checkpoint (.npz) to start from (a new trial log)", None, None),
    "save_path": (
        "tdavq_checkpoint.npz",
        "checkpoint written every save_every trials, by ~/save and at the end; the trial log "
        "is <save_path without .npz>.trials.csv beside it",
        None,
        None,
    ),
    "save_every": (1, "autosave the checkpoint every N trials (0 = only at the end)", 0, 10**9),
    "resume": (
        False,
        "continue from save_path and its trial log if they exist (trial numbers, epsilon, "
        "merges and the log carry on)",
        None,
        None,
    ),
    "max_trials": (
        0,
        "stop learning after this many trials (0 = run.trials; -1 = never)",
        -1,
        10**9,
    ),
    "exit_when_done": (
        False,
        "shut the node down after max_trials (for scripted runs)",
        None,
        None,
    ),
    "snapshot_every": (1, "publish ~/snapshot and ~/codebook every N trials", 1, 10**9),
    "seed": (0, "learner random seed", 0, 2**31 - 1),
}

#: Descriptions of the task-file groups' parameters (learner.*, task.*, run.*, grid.*).
FILE_DOCS: dict[str, str] = {
    "learner.kind": "tdavq (adaptive codebook) or grid (uniform-grid control)",
    "learner.chi": "accReward threshold chi for appending a codeword",
    "learner.delta": "minimum resolution delta (scaled units)",
    "learner.rho": "merge threshold rho on the Q-profile difference",
    "learner.alpha": "TD step size alpha",
    "learner.gamma": "discount gamma",
    "learner.lam": "trace decay lambda",
    "learner.q_init": "initial action value",
    "learner.epsilon_start": "epsilon at trial 0",
    "learner.epsilon_end": "epsilon after the decay",
    "learner.epsilon_decay_trials": "trials over which epsilon decays",
    "learner.state_limit": "refuse states with a scaled component beyond +- this",
    "learner.ez_mu": "ez-greedy: zeta exponent mu of the repeat length (> 1)",
    "learner.ez_max": "ez-greedy: longest repeat of an exploratory action (steps)",
    "task.workspace": "where the robot can be, [x0, y0, x1, y1] units; poses beyond are rejected",
    "task.workspace_margin": "units of slack around task.workspace before a pose is rejected",
    "task.max_force": "peg: |Fx|, |Fy| above this (N) are rejected as glitches (0 = off)",
    "task.max_torque": "peg: |Mz| above this (N m) is rejected as a glitch (0 = off)",
    "run.trials": "trials in a run",
    "run.max_steps": "step limit of a trial",
    "run.merge_every": "merge the codebook every N trials (0 = never)",
}


def trial_budget(max_trials: int, cfg: RunConfig) -> int:
    """The trainer's budget for the ``max_trials`` parameter: 0 = the task file's run.trials,
    -1 = never stop (the trainer's 0)."""
    return {0: cfg.trials, -1: 0}.get(max_trials, max_trials)


def _choice_doc(key: str) -> str:
    name = key.split(".", 1)[-1]
    if key.startswith("learner.") and name in CHOICES:
        return f"{name}: one of {', '.join(CHOICES[name])} (README: Options)"
    return ""


#: What may change while the node runs: applied at once through the set-parameters callback
#: (or refused with the reason). Everything else is read-only: a set is refused by ROS itself.
DYNAMIC = {
    "learner.epsilon_start",
    "learner.epsilon_end",
    "learner.epsilon_decay_trials",
    "learner.epsilon_schedule",
    "learner.rho",
    "run.merge_every",
    "speed",
    "max_speed",
    "max_trials",
    "input_timeout",
    "reset_timeout",
    "stale_after",
    "max_future",
    "snapshot_every",
    "save_every",
}

#: Ranges of the task file's numbers (lo, hi), for their descriptors; the full checks (open
#: intervals, consistency) are LearnerConfig's and TaskParams'.
BIG = 1e12
FILE_RANGES: dict[str, tuple[float, float]] = {
    "learner.chi": (-BIG, BIG),
    "learner.delta": (0.0, BIG),
    "learner.rho": (0.0, BIG),
    "learner.alpha": (0.0, 1.0),
    "learner.gamma": (0.0, 1.0),
    "learner.lam": (0.0, 1.0),
    "learner.q_init": (-BIG, BIG),
    "learner.epsilon_start": (0.0, 1.0),
    "learner.epsilon_end": (0.0, 1.0),
    "learner.epsilon_decay_trials": (1, 10**9),
    "learner.state_limit": (0.0, BIG),
    "learner.ez_mu": (1.0, BIG),
    "learner.ez_max": (1, 10**9),
    "task.unit": (0.0, BIG),
    "task.step": (0.0, BIG),
    "task.insert_depth": (0.0, BIG),
    "task.goal_reward": (-BIG, BIG),
    "task.bump_penalty": (-BIG, BIG),
    "task.step_reward": (-BIG, BIG),
    "task.force_scale": (0.0, BIG),
    "task.torque_scale": (0.0, BIG),
    "task.workspace_margin": (0.0, BIG),
    "task.max_force": (0.0, BIG),
    "task.max_torque": (0.0, BIG),
    "run.trials": (0, 10**9),
    "run.max_steps": (1, 10**9),
    "run.merge_every": (0, 10**9),
}


def file_keys(path: Path) -> dict[str, Any]:
    """Every task-file parameter with the file's value or the code's default."""
    defaults = read_params(path, "tdavq_planner")
    full = {
        f"learner.{k}": v
        for k, v in LearnerConfig().to_dict().items()
        if k not in ("dim", "n_actions", "scale")
    }
    full.update(
        {
            f"task.{f.name}": getattr(TaskParams(), f.name)
            for f in dataclasses.fields(TaskParams)
            if f.name != "extra"
        }
    )
    full["learner.kind"] = "tdavq"
    full.update({k: v for k, v in defaults.items() if k not in NODE_PARAMS})
    for key, default in full.items():
        if isinstance(default, tuple):  # ROS parameters hold lists, not tuples
            full[key] = [float(x) for x in default]
    return full


def declare(node: Any) -> Path:
    """Declare every parameter on ``node`` (descriptions, ranges, read-only for what cannot
    change in a run); returns the task file. Raises ValueError for an unreadable task file."""
    _, doc, _, _ = NODE_PARAMS["task_file"]
    name = node.declare_parameter(
        "task_file", "", ros_io.descriptor("task_file", doc, "", read_only=True)
    ).value
    path = Path(name) if name else config_dir() / "open_maze.yaml"
    defaults = read_params(path, "tdavq_planner")
    for key, (default, doc, lo, hi) in NODE_PARAMS.items():
        if key != "task_file":
            default = defaults.get(key, default)  # the task file may set node defaults
            node.declare_parameter(
                key, default, ros_io.descriptor(key, doc, default, lo, hi, key not in DYNAMIC)
            )
    for key, default in file_keys(path).items():
        doc = FILE_DOCS.get(key) or _choice_doc(key) or f"{key} (see README)"
        lo, hi = FILE_RANGES.get(key, (None, None))
        d = ros_io.descriptor(key, doc, default, lo, hi, key not in DYNAMIC)
        if default == []:  # an empty list has no type for ROS: declare it as doubles
            d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        node.declare_parameter(key, default, d)
    return path


def validate(node: Any, path: Path) -> tuple[RunConfig, dict[str, Any]]:
    """The run configuration and the node's own values from the parameters as they are now.

    Raises ValueError naming the first bad or unknown parameter."""
    p = {k: node.get_parameter(k).value for k in NODE_PARAMS}
    values = {}
    for key in file_keys(path):
        v = node.get_parameter(key).value
        values[key] = list(v) if isinstance(v, (list, tuple)) else v
    unknown = sorted(
        set(getattr(node, "_parameter_overrides", {})) - set(values) - set(p) - {"use_sim_time"}
    )
    if unknown:
        raise ValueError(f"unknown parameter(s): {', '.join(unknown)}")
    if p["reset_mode"] not in RESET_MODES:
        raise ValueError(
            f"reset_mode must be one of {', '.join(RESET_MODES)}; got {p['reset_mode']!r}"
        )
    if p["control_loop"] not in LOOPS:
        raise ValueError(
            f"control_loop must be one of {', '.join(LOOPS)}; got {p['control_loop']!r}"
        )
    if p["pose_type"] not in ("pose", "odometry"):
        raise ValueError(f"pose_type must be pose or odometry; got {p['pose_type']!r}")
    cfg = RunConfig.from_params(values, path)  # ValueError names the bad parameter
    if p["checkpoint"] and not Path(p["checkpoint"]).is_file():
        raise ValueError(f"checkpoint: no such file {p['checkpoint']!r}")
    return cfg, p


def check_change(name: str, value: Any, cfg: RunConfig | None) -> str | None:
    """Why a run-time change of ``name`` to ``value`` is refused, or None (ranges and types are
    ROS's own checks, from the descriptors)."""
    if name.startswith("learner.") and cfg is not None:
        try:
            cfg.learner.replace(**{name.split(".", 1)[1]: value})
        except (ValueError, TypeError) as e:
            return str(e)
    if name == "learner.epsilon_schedule" and value not in CHOICES["epsilon_schedule"]:
        return f"epsilon_schedule must be one of {', '.join(CHOICES['epsilon_schedule'])}"
    return None
