"""The online session's settings at run time: which changes are refused and why, and where each
accepted one lands (the learner, the trainer's cadences and budget, the reset loop, the input
gate, the localiser, the running move's limits). ROS-free; the planner node's set-parameters
callbacks call ``OnlineSession.check`` and ``apply``, which call these."""

from __future__ import annotations

from typing import Any

from .motion import MOTION_SETTINGS, MoveLimits
from .run_config import RunParams
from .start import explore, run_budget


def check(ses: Any, name: str, value: Any) -> str | None:
    """Why a run-time change is refused, or None."""
    try:
        _changed(ses, name, value)
    except (ValueError, TypeError) as e:
        return str(e)
    return None


def _changed(ses: Any, name: str, value: Any) -> tuple[Any, Any]:
    if name == "stop_distance" and value > 0.0 and not ses.scanning:
        raise ValueError(
            "no scan is subscribed (stop_distance was 0 at configure, or the task has no "
            "range input): cleanup, set it, configure"
        )
    if name == "move_target" and value == "lattice" and ses.cfg.task.kind != "maze":
        raise ValueError("lattice needs the compass actions of a maze task")
    group, _, key = name.rpartition(".")
    if group == "learner":
        return ses.cfg.learner.replace(**{key: value}), ses.s
    if group == "run":
        return RunParams(**{key: value}), ses.s
    return None, ses.s.replace(**{name: value})


def apply(ses: Any, name: str, value: Any) -> None:
    """Apply a change ``check`` accepted, at once."""
    new, ses.s = _changed(ses, name, value)
    tr, a = ses.trainer, ses.agent
    if name.startswith("learner."):
        a.config = new
        ses.cfg = ses.cfg.replace(learner=new)
        if not a.in_trial:
            a.epsilon = a.config.epsilon(a.trial)
        explore(a, ses.s)  # this run's own epsilon or evaluation stays
    elif name == "run.merge_every":
        tr.merge_every = value
        ses.cfg = ses.cfg.replace(merge_every=value)
    elif name == "max_trials":
        tr.set_budget(run_budget(value, ses.cfg.trials, tr.start_trial))
        if ses.active:
            ses.trials.activate()  # a run that was done goes on: reset first
    elif name == "save_every":
        tr.save_every = value
    elif name == "reset_timeout":
        ses.trials.resets.timeout = value
    elif name in ("stale_after", "max_future", "max_pose_std"):
        setattr(ses.gate, name, value)
    elif name == "relocalization_jump" and ses.loc is not None:
        ses.loc.jump_limit = value
    elif name == "map_pose_travel" and ses.loc is not None:
        ses.loc.travel_limit = value
    elif name in MOTION_SETTINGS:  # the running move too: max_speed clamps at once
        ses.motion.set_limits(MoveLimits.of(ses.s, ses.step_m, ses.period, ses._lattice()))
