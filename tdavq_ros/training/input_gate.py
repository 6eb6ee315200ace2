"""What may reach the learner: every input message passes this gate or is counted by reason.

Plain Python (no rclpy; stamps and clock readings in seconds), so it is tested without ROS. A
message is rejected, in this order, for: a wrong ``frame`` (the contract names one), a value the
task calls impossible (``nan``/inf, a pose outside the ``workspace``, a ``wrench`` beyond the
plausible), a stamp older than ``stale_after`` or further ahead than ``max_future`` of the
node's clock, or a stamp older than the last one accepted on the same input (``order``). A pose
(``POSE``) is first checked for its ``orientation`` (a quaternion that is not finite or not of
unit norm within ``QUAT_TOL``: its yaw means nothing) and, with ``max_pose_std``, for being
``uncertain`` (a localiser that has lost the robot). A scan (``range``) is in the scanner's own
frame and its beams are checked one by one (``motion/scan.py``): only its stamp is judged here.
When an input falls silent its last stamp is forgotten (``forget``): a restarted driver may start
its clock anywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from .online_status import OK, WARN, Status

#: Why an input message was rejected (counted per reason in /diagnostics).
REASONS = ("nan", "frame", "orientation", "uncertain", "stale", "future", "order", "workspace",
           "wrench", "learner")  # fmt: skip
#: what a pose from the node holds (``nodes/inputs.pose_in``): position (m), yaw (rad), the
#: orientation quaternion's squared norm, the position's standard deviation (m)
POSE = ("x", "y", "yaw", "q_norm2", "std")
#: the inputs that are poses: the robot's (odometry beside a localiser) and a localiser's
POSES = ("pose", "map_pose")
#: how far from 1 a quaternion's squared norm may be (float32 drivers are within 1e-6)
QUAT_TOL = 0.01


class InputGate:
    def __init__(
        self,
        frame: str,
        reject_value: Callable[[str, Any], str | None],
        stale_after: float,
        max_future: float,
        max_pose_std: float,
        frames: dict[str, str] | None = None,
        raw: tuple[str, ...] = (),
    ) -> None:
        """``reject_value(name, value)`` is the task's check (None: plausible); ``stale_after``,
        ``max_future`` (s) and ``max_pose_std`` (m) 0: off, as the planner's settings of those
        names. ``frames``: an input's own frame where it is not ``frame`` (odometry beside a
        localiser); ``raw``: inputs whose values the task does not judge (odometry in its own
        frame: only finite), as the pose composed from them is."""
        self.frame, self.frames, self.raw = frame, frames or {}, raw
        self.reject_value = reject_value
        self.stale_after, self.max_future = stale_after, max_future
        self.max_pose_std = max_pose_std
        self.rejected = dict.fromkeys(REASONS, 0)
        self.received: dict[str, int] = {}  # messages that reached the gate, per input
        self.stamp: dict[str, float] = {}  # last accepted stamp per input

    def check(self, name: str, frame: str, value: Any, stamp: float, now: float) -> bool:
        """True if the message may be used (its stamp is then remembered); else counted."""
        self.received[name] = self.received.get(name, 0) + 1
        why = self.why(name, frame, value, stamp, now)
        if why is not None:
            self.rejected[why] += 1
            return False
        self.stamp[name] = stamp
        return True

    def why(self, name: str, frame: str, value: Any, stamp: float, now: float) -> str | None:
        """The reason a message is rejected, or None (nothing is counted or remembered)."""
        if name != "range":  # a scan's frame is the scanner's, its beams judged one by one
            if frame != self.frames.get(name, self.frame):
                return "frame"
            if name in POSES and len(value) == len(POSE):  # else a bare position (headless)
                if not abs(value[3] - 1.0) <= QUAT_TOL:  # NaN fails too
                    return "orientation"
                if self.max_pose_std > 0.0 and not value[4] <= self.max_pose_std:
                    return "uncertain"
                value = value[:2]  # the task judges the position
            if name in self.raw:  # in its own frame: the task judges what is made of it
                why = None if math.isfinite(sum(value)) else "nan"
            else:
                why = self.reject_value("pose" if name in POSES else name, value)
            if why is not None:
                return why
        if not math.isfinite(stamp):
            return "nan"
        if now > 0.0:  # sim time before the first /clock reads 0: nothing to compare with
            if self.stale_after > 0.0 and now - stamp > self.stale_after:
                return "stale"
            if self.max_future > 0.0 and stamp - now > self.max_future:
                return "future"
        if stamp < self.stamp.get(name, -math.inf):
            return "order"
        return None

    def forget(self, name: str) -> None:
        self.stamp.pop(name, None)

    def status(self, silent: list[str]) -> Status:
        """Rejections by reason, and which needed inputs are silent."""
        msg = f"silent: {', '.join(silent)} (zero velocity)" if silent else "ok"
        values = {f"received_{k}": v for k, v in sorted(self.received.items())}
        values.update({f"rejected_{k}": v for k, v in self.rejected.items()})
        return Status("inputs", WARN if silent else OK, msg, {**values, "silent": ",".join(silent)})
