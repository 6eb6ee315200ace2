"""The planner's input messages as the online session takes them (numpy, once, at the
boundary): poses of three types with their yaw and spread, the wrench, a scan with its own
geometry. Never raises for a message of the right type, whatever its numbers."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tdavq_ros.training.motion.scan import Scan


def planar_pose(position: Any, q: Any, std: float = 0.0) -> np.ndarray:
    """A pose as the session takes it (``training/input_gate.POSE``): ``[x, y, yaw, |q|^2,
    std]``: the position (m), the yaw of the orientation quaternion (rad, REP 103), its squared
    norm (the gate rejects a non-unit or non-finite one) and the position's standard deviation
    (m; 0 for a message without a covariance). Never raises, whatever the numbers."""
    x, y, z, w = q.x, q.y, q.z, q.w
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([position.x, position.y, yaw, x * x + y * y + z * z + w * w, std])


def pose_in(msg: Any) -> np.ndarray:
    """geometry_msgs/PoseStamped."""
    p = msg.pose
    return planar_pose(p.position, p.orientation)


def odometry_in(msg: Any) -> np.ndarray:
    """nav_msgs/Odometry: the pose part (in ``header.frame_id``, e.g. odom)."""
    p = msg.pose.pose
    return planar_pose(p.position, p.orientation)


def xy_std(cov: Any) -> float:
    """The largest standard deviation (m) of a 6 x 6 pose covariance's x-y block (row-major,
    as geometry_msgs/PoseWithCovariance has it); NaN for a block that is not a covariance."""
    a, b, d = float(cov[0]), 0.5 * (float(cov[1]) + float(cov[6])), float(cov[7])
    half = 0.5 * (a - d)
    top = 0.5 * (a + d) + math.sqrt(half * half + b * b)  # the larger eigenvalue
    return math.sqrt(top) if top >= 0.0 else math.nan


def pose_cov_in(msg: Any) -> np.ndarray:
    """geometry_msgs/PoseWithCovarianceStamped (AMCL's ``amcl_pose``), with its x-y standard
    deviation."""
    p = msg.pose
    return planar_pose(p.pose.position, p.pose.orientation, xy_std(p.covariance))


def wrench_in(msg: Any) -> np.ndarray:
    w = msg.wrench
    return np.array([w.force.x, w.force.y, w.torque.z])


def scan_in(msg: Any) -> Scan:
    """sensor_msgs/LaserScan, with its own geometry (``training/motion/scan.py``)."""
    return Scan(msg.angle_min, msg.angle_increment, msg.range_min, msg.range_max, msg.ranges)
