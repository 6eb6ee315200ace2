"""The planner's parameters, declared from the one schema: its own (``PlannerSettings``) and
every key of the task file's groups (``run_config.GROUPS``).

The task file is read once, when the parameters are declared: its values are the declared
defaults (so ``-p task_file:=my.yaml`` alone is enough), and a key it has that no schema
declares stops the node with the key's name.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult

from tdavq_ros.core import schema
from tdavq_ros.nodes import ros_io
from tdavq_ros.training import run_config
from tdavq_ros.training.online import OnlineSession
from tdavq_ros.training.run_config import GROUPS, RunConfig, RunParams
from tdavq_ros.training.settings import PlannerSettings


def declare(node: Any) -> tuple[Path, list[str], dict[str, Any]]:
    """Declare every parameter on ``node``; returns the task file, the task-file keys and the
    file's own values (to say whether parameters override them). Raises ValueError for an
    unreadable task file or one with an unknown key."""
    f, spec = schema.specs(PlannerSettings)["task_file"]
    name = node.declare_parameter(
        "task_file", f.default, ros_io.descriptor("task_file", spec.doc, "", read_only=True)
    ).value
    path = Path(name) if name else run_config.config_dir() / "open_maze.yaml"
    values = run_config.read_params(path, run_config.PLANNER_NODE)
    RunConfig.from_params(values, path)  # an unknown or bad key in the file: ValueError
    ros_io.declare_settings(node, PlannerSettings, "", values, skip=("task_file",))
    keys: list[str] = []
    for group, classes in GROUPS.items():
        for cls in classes:
            keys += ros_io.declare_settings(node, cls, f"{group}.", values)
    return path, keys, values


def overridden(node: Any, keys: list[str], file_values: dict[str, Any]) -> list[str]:
    """The task-file keys whose value came from the parameters (a --params-file, -p) and
    differs from the task file's."""
    over = getattr(node, "_parameter_overrides", {})
    return [k for k in keys if k in over
            and ros_io.setting_value(over[k].value) != file_values.get(k)]  # fmt: skip


def read(node: Any, path: Path, keys: list[str]) -> tuple[RunConfig, PlannerSettings]:
    """The run configuration and the node's settings from the parameters as they are now.
    Raises ValueError naming the first bad or unknown parameter."""
    own = {k: node.get_parameter(k).value for k in schema.params(PlannerSettings)}
    values = {}
    for key in keys:
        values[key] = ros_io.setting_value(node.get_parameter(key).value)
    unknown = sorted(
        set(getattr(node, "_parameter_overrides", {})) - set(values) - set(own) - {"use_sim_time"}
    )
    if unknown:
        raise ValueError(f"unknown parameter(s): {', '.join(unknown)}")
    settings = PlannerSettings.from_dict(own)
    if settings.checkpoint and not Path(settings.checkpoint).is_file():
        raise ValueError(f"checkpoint: no such file {settings.checkpoint!r}")
    return RunConfig.from_params(values, path), settings


RUNTIME = (
    schema.runtime(PlannerSettings)
    | {f"learner.{n}" for n in schema.runtime(run_config.LearnerConfig)}
    | {f"run.{n}" for n in schema.runtime(RunParams)}
)


def refusal(name: str, value: Any, session: OnlineSession | None) -> str | None:
    """Why a run-time change is refused, or None (types and closed ranges are checked by ROS
    from the descriptors; this adds the rest of the schema: open bounds, choices, and the
    learner's consistency)."""
    if name not in RUNTIME:
        return None
    if session is not None:
        return session.check(name, value)
    group, _, key = name.rpartition(".")
    cls = {"": PlannerSettings, "learner": run_config.LearnerConfig, "run": RunParams}[group]
    f, spec = schema.specs(cls)[key]
    try:
        schema.coerce(name, schema.kind(f), spec, value)
    except ValueError as e:
        return str(e)
    return None


def check_changes(params: list[Any], session: OnlineSession | None) -> SetParametersResult:
    """The set-parameters check: all or nothing; read-only parameters never get here (ROS
    refuses them itself)."""
    for prm in params:
        if prm.name == "use_sim_time" and session is not None:
            return SetParametersResult(
                successful=False,
                reason="use_sim_time is fixed while configured (the clock mode): cleanup, set "
                "it, configure",
            )
        why = refusal(prm.name, prm.value, session)
        if why:
            return SetParametersResult(successful=False, reason=f"{prm.name}: {why}")
    return SetParametersResult(successful=True)


def apply_changes(params: list[Any], session: OnlineSession | None, log: Any) -> None:
    """After a successful set: each run-time change applied to the session at once (while
    unconfigured they are read at configure)."""
    if session is None:
        return
    for prm in params:
        if prm.name in RUNTIME:
            session.apply(prm.name, prm.value)
            log(f"parameter {prm.name} = {prm.value!r} applied")
