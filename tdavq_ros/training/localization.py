"""The planner's map pose when a localiser speaks only on motion (``map_pose: true``; ROS-free).

The odometry comes on ``pose`` (in ``odom_frame``) at its own rate; a localiser's pose (AMCL's
``amcl_pose``, geometry_msgs/PoseWithCovarianceStamped in ``frame_id``, latched) comes on
``map_pose`` when it starts and then only after the robot moved. The pose the session uses is
the localiser's last pose composed with the odometry since its stamp (``motion/poses.py``), at
the odometry's rate, so the robot moves between fixes and no fix is ever waited for:

- before the first fix there is no pose (the robot stands; ``/diagnostics`` says so);
- a fix that moves the pose now by more than ``relocalization_jump`` is a relocalisation: the
  session ends the running move and the learner learns nothing from the jump; a smaller one
  is a correction and only restarts the running move's stall windows;
- the input gate judges each fix as a pose (frame, orientation, ``max_pose_std``, workspace,
  stamps): one it rejects never enters the transform;
- once the odometry has carried the pose ``map_pose_travel`` metres past the last fix's stamp,
  the localiser is taken to be gone: the session stops the robot (silent: ``map_pose``) until a
  fix comes (a restarted AMCL publishes one at once, latched).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .motion import OBSTACLE, RELOCALIZED
from .motion.poses import Localizer
from .online_status import OK, WARN, Status
from .trainer import Phase


class Localization:
    def __init__(self, relocalization_jump: float, map_pose_travel: float) -> None:
        self.jump_limit, self.travel_limit = relocalization_jump, map_pose_travel
        self.loc = Localizer()
        self.relocalizations = 0
        self.std = 0.0  # the last fix's standard deviation (m)

    @property
    def history(self) -> Any:
        """The odometry's poses (continuous, unlike the map pose: a scan is moved by them)."""
        return self.loc.odom

    def odometry(self, value: Any, stamp: float) -> np.ndarray | None:
        """An odometry pose ``[x, y, yaw, ...]`` (the gate passed it): the map pose now as the
        session takes a pose (``[x, y, yaw, 1, std]``), or None before the first fix."""
        self.loc.odometry(stamp, (float(value[0]), float(value[1]), float(value[2])))
        return self.pose()

    def pose(self) -> np.ndarray | None:
        """The map pose now (``[x, y, yaw, 1, std]``), or None before the first fix."""
        p = self.loc.map_pose()
        return None if p is None else np.array([p[0], p[1], p[2], 1.0, self.std])

    def fix(self, value: Any, stamp: float) -> bool:
        """A localiser pose (the gate passed it): True if it relocalised the robot (moved its
        pose now by more than ``relocalization_jump``)."""
        self.std = float(value[4]) if len(value) > 4 else 0.0
        jump = self.loc.fix(stamp, (float(value[0]), float(value[1]), float(value[2])))
        if jump > self.jump_limit:
            self.relocalizations += 1
            return True
        return False

    def lost(self) -> bool:
        """The odometry carried the pose further than ``map_pose_travel`` past the last fix."""
        return self.loc.map_odom is not None and self.loc.travel > self.travel_limit

    def forget(self) -> None:
        """The odometry went silent: a restarted driver's frame may have moved, so the
        transform is kept (the map did not move) but the odometry's history is not."""
        self.loc.odom.clear()

    def status(self) -> Status:
        loc = self.loc
        if loc.map_odom is None:
            level, msg = WARN, "no localiser pose yet on map_pose: the robot stands"
        elif self.lost():
            level, msg = WARN, (f"the localiser said nothing over {loc.travel:.2f} m of "
                                "odometry: robot stopped")  # fmt: skip
        else:
            level, msg = OK, f"{loc.fixes} fixes, {self.relocalizations} relocalisations"
        tx, ty, tyaw = loc.map_odom or (0.0, 0.0, 0.0)
        return Status("localization", level, msg, {
            "fixes": loc.fixes,
            "relocalizations": self.relocalizations,
            "last_jump_m": f"{loc.last_jump:.3f}",
            "travel_since_fix_m": f"{loc.travel:.3f}",
            "map_odom": f"{tx:.3f},{ty:.3f},{tyaw:.3f}",
            "std_m": f"{self.std:.3f}",
        })  # fmt: skip


def localized(ses: Any, name: str, value: Any, stamp: float, now: float) -> Any:
    """The online session's ``map_pose`` inputs: a fix (None: nothing more to do with it) or
    an odometry pose (the map pose made of it, or None: no fix yet, or outside the
    workspace)."""
    loc = ses.loc
    if name == "map_pose":
        if loc.fix(value, stamp):
            _relocalized(ses, now)
        elif ses.motion.move is not None:  # a correction: the windows start anew
            ses.motion.move.rebase(now)
        ses.heard[name] = ses.wall()
        return None
    ses.heard["pose"] = ses.wall()  # the odometry speaks; the fix is judged apart
    pose = loc.odometry(value, stamp)
    if pose is None:
        return None
    why = ses.task.reject("pose", pose[:2])
    if why is not None:
        ses.gate.rejected[why] += 1
        return None
    return pose


def _relocalized(ses: Any, now: float) -> None:
    """A relocalisation jump: the running move ends where the robot now is, nothing is
    learnt from it, and the trial goes on from the new pose."""
    ses.hooks.warn(
        f"relocalised by {ses.loc.loc.last_jump:.2f} m: the running move ends, nothing "
        "learnt from the jump"
    )
    mo, obs = ses.motion, ses.loc.pose()
    if ses.trainer.phase is not Phase.RUNNING or obs is None or not ses.active:
        return
    if mo.move is not None:
        mo.ended(RELOCALIZED, now, ses.agent.trial + 1)
    mo.stop()
    ses.latest["pose"] = obs
    u = ses.trainer.relocate(ses._observed(), ses.s.relocation_traces == "keep")
    if u >= 0:
        if mo.start(u, obs, ses.obs_t, ses.scan(), ses.move_lattice()) == OBSTACLE:
            mo.held = OBSTACLE  # the learner takes it at the next tick
