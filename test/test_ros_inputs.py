"""The planner's inputs as messages: pose types, yaw from the orientation (REP 103), a
covariance's standard deviation, scans with their own geometry (real message classes, no DDS)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import LaserScan

from tdavq_ros.nodes import inputs
from tdavq_ros.training.input_gate import POSE


def quaternion(yaw: float, roll: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``roll`` about x, then ``yaw`` about z (z * x)."""
    cy, sy, cr, sr = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(roll / 2), math.sin(roll / 2)
    return (cy * sr, sy * sr, sy * cr, cy * cr)


def fill(p, xy, q) -> None:
    p.position.x, p.position.y = xy
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q


@pytest.mark.parametrize("yaw", [0.0, 0.3, math.pi / 2, 2.5, -3.0, -math.pi / 2])
def test_each_pose_type_gives_the_position_and_the_yaw_of_its_orientation(yaw):
    ps, od, pc = PoseStamped(), Odometry(), PoseWithCovarianceStamped()
    for p in (ps.pose, od.pose.pose, pc.pose.pose):
        fill(p, (1.5, -2.0), quaternion(yaw, roll=0.01))  # a slightly tilted base: yaw still
    for v in (inputs.pose_in(ps), inputs.odometry_in(od), inputs.pose_cov_in(pc)):
        assert len(v) == len(POSE)
        assert v[0] == 1.5 and v[1] == -2.0
        assert math.isclose(math.remainder(v[2] - yaw, 2 * math.pi), 0.0, abs_tol=1e-9)
        assert v[3] == pytest.approx(1.0) and v[4] == 0.0


def test_a_default_message_has_a_unit_quaternion_and_garbage_gives_numbers_not_errors():
    """ROS 2's Quaternion defaults to w = 1 (a publisher that never sets it passes the
    gate); NaN, inf and a huge quaternion convert without raising."""
    v = inputs.pose_in(PoseStamped())
    assert (v[2], v[3]) == (0.0, 1.0)
    for q in [(math.nan, 0, 0, 1), (0, 0, math.inf, math.inf), (1e300, 1e300, 1e300, 1e300)]:
        m = PoseStamped()
        fill(m.pose, (0.0, 0.0), q)
        out = inputs.pose_in(m)
        assert not abs(out[3] - 1.0) <= 0.01  # the gate rejects it as orientation


def test_the_position_std_is_the_larger_axis_of_the_xy_covariance():
    """Against numpy's eigenvalues of the 2 x 2 block; a negative variance or NaN is no
    covariance (NaN, which the gate rejects as uncertain)."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        a = rng.normal(size=(2, 2))
        block = a @ a.T
        cov = np.zeros(36)
        cov[[0, 1, 6, 7]] = block.ravel()
        cov[14] = cov[21] = 99.0  # z and roll: not the planar position
        assert inputs.xy_std(cov) == pytest.approx(math.sqrt(np.linalg.eigvalsh(block)[-1]))
    bad = np.zeros(36)
    bad[0] = bad[7] = -1.0
    assert math.isnan(inputs.xy_std(bad))
    bad[0] = math.nan
    assert math.isnan(inputs.xy_std(bad))
    m = PoseWithCovarianceStamped()
    m.pose.covariance[0], m.pose.covariance[7] = 0.04, 0.09  # std 0.2 and 0.3 m
    assert inputs.pose_cov_in(m)[4] == pytest.approx(0.3)


def test_a_scan_keeps_its_geometry_and_its_valid_beams():
    m = LaserScan()
    m.angle_min, m.angle_increment = -math.pi / 2, math.pi / 2
    m.range_min, m.range_max = 0.1, 5.0
    m.ranges = [1.0, math.inf, 2.0]  # right, ahead (nothing), left
    sc = inputs.scan_in(m)
    assert len(sc) == 2
    assert sc.ahead(-math.pi / 2, 0.1) == pytest.approx(1.0)  # to the right
    assert sc.ahead(math.pi / 2, 0.1) == pytest.approx(2.0)
    assert sc.ahead(0.0, 0.1) == math.inf


def test_a_wrench_gives_the_planar_force_and_the_moment_about_z():
    m = WrenchStamped()
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = 1.5, -2.0, 9.0
    m.wrench.torque.x, m.wrench.torque.z = 7.0, 0.25
    assert inputs.wrench_in(m).tolist() == [1.5, -2.0, 0.25]
