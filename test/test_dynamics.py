"""The realistic sim's base (no ROS): its lag, limits, latency and noise against the closed
forms, and the worlds' continuous motion (walls stop and slide it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.dynamics import BaseDynamics, RealisticRobot
from sim_bridge.params import SimSettings, WorldParams
from sim_bridge.worlds import make_world
from tdavq_ros.training.motion import wrap

CONFIG = Path(__file__).resolve().parents[1] / "config"


def drive(base: BaseDynamics, v, seconds: float, dt: float = 1e-4, t0: float = 0.0):
    """Command ``v`` at t0 and integrate; (times, positions along x, velocities)."""
    base.command(v, t0)
    ts, xs, vs, x = [], [], [], 0.0
    for k in range(1, round(seconds / dt) + 1):
        t = t0 + k * dt
        vx, _ = base.step(t, dt)
        x += vx * dt
        ts.append(t)
        xs.append(x)
        vs.append(vx)
    return np.array(ts), np.array(xs), np.array(vs)


def test_first_order_lag_follows_the_closed_form():
    tau, v = 0.02, 1.5
    ts, xs, vs = drive(BaseDynamics(SimSettings(tau=tau), 0), (v, 0.0), 0.1)
    np.testing.assert_allclose(vs, v * (1 - np.exp(-ts / tau)), atol=1e-9)
    np.testing.assert_allclose(xs, v * (ts - tau * (1 - np.exp(-ts / tau))), atol=1e-3 * v * 0.1)


def test_latency_delays_a_command_and_the_limits_hold():
    base = BaseDynamics(SimSettings(latency=0.03), 0)
    ts, xs, vs = drive(base, (2.0, 0.0), 0.1)
    # the velocity over (t - dt, t] is the one in effect at t - dt: 2 m/s from the step after
    assert np.all(vs[ts < 0.03 + 1e-9] == 0.0) and np.all(vs[ts > 0.03 + 1e-9] == 2.0)
    base = BaseDynamics(SimSettings(max_accel=10.0, speed_limit=0.5), 0)
    ts, xs, vs = drive(base, (2.0, 0.0), 0.1)
    assert np.max(np.diff(np.concatenate([[0.0], vs]))) <= 10.0 * 1e-4 + 1e-12
    assert vs.max() == pytest.approx(0.5) and vs[ts < 0.04].max() < 0.5  # 0.05 s to get there


def test_pose_noise_has_its_standard_deviation_and_halt_stops_everything():
    base = BaseDynamics(SimSettings(pose_noise=0.01), 4)
    samples = np.array([base.odometry([1.0, 2.0]) for _ in range(4000)])
    assert samples.mean(axis=0) == pytest.approx([1.0, 2.0], abs=1e-3)
    assert samples.std(axis=0) == pytest.approx([0.01, 0.01], rel=0.05)
    base.command((1.0, 0.0), 0.0)
    base.step(0.1, 0.1)
    base.command((3.0, 0.0), 0.2)
    base.halt()
    assert base.step(1.0, 0.1) == (0.0, 0.0) and base.v == (0.0, 0.0)


@pytest.fixture
def maze():
    w = make_world(WorldParams.from_file(CONFIG / "open_maze.yaml"))
    yield w
    w.close()


def test_the_maze_glides_stops_at_a_wall_and_slides_along_it(maze):
    maze.reset(options={"start": (0.5, 0.5)})
    assert maze.glide(1.0, 0.0) is False and maze.pos == pytest.approx([1.5, 0.5])
    # south: the outer wall at y = 0 stops the robot's edge (radius 0.25) within a substep
    assert maze.glide(0.0, -1.0) is True
    assert 0.25 <= maze.pos[1] <= 0.25 + 0.05 + 1e-9 and maze.pos[0] == pytest.approx(1.5)
    y = maze.pos[1]
    assert maze.glide(1.0, -1.0) is True  # into the wall, diagonally: it slides east
    assert maze.pos[0] == pytest.approx(2.5) and maze.pos[1] == pytest.approx(y)
    assert maze.is_free(*maze.pos)


def test_a_lag_free_realistic_base_at_one_step_per_period_moves_as_the_ideal_sim(maze):
    """Without lag, latency or noise, a command of one step per period moves one step."""
    s = SimSettings(dynamics="realistic", substeps=10)
    robot = RealisticRobot(maze, s, 0)
    maze.reset(options={"start": (0.5, 0.5)})
    period, unit = 0.1, maze.unit
    robot.command((0.0, 1.0 * unit / period), 0.0)  # north at one unit per period
    for k in range(3):
        contact, moved = robot.advance(k * period, period)
        assert not contact and moved == pytest.approx(unit)
    assert maze.pos == pytest.approx([0.5, 3.5])
    np.testing.assert_allclose(robot.observation(scan=False)["pose"], [0.5 * unit, 3.5 * unit])


def test_the_peg_push_is_the_step_of_an_action():
    p = WorldParams.from_file(CONFIG / "peg_in_hole.yaml")
    a, b = make_world(p), make_world(p)
    try:
        a.reset(options={"start": (20.0, 3.0)})
        b.reset(options={"start": (20.0, 3.0)})
        for action in (6, 6, 6, 5, 0, 1):  # down into the surface, then along and up
            oa = a.step(action)[0]
            b.push(*b._moves[action])
            ob = b.observation()
            np.testing.assert_array_equal(oa["pose"], ob["pose"])
            np.testing.assert_array_equal(oa["wrench"], ob["wrench"])
        assert b.touching == a.touching
    finally:
        a.close()
        b.close()


def test_the_realistic_peg_stops_on_the_surface_and_reports_the_contact():
    p = WorldParams.from_file(CONFIG / "peg_in_hole.yaml")
    w = make_world(p)
    try:
        w.reset(options={"start": (20.0, 3.0)})
        robot = RealisticRobot(w, SimSettings(dynamics="realistic", tau=0.01), 0)
        speed = p.step * p.unit / p.dt  # one unit per physics step
        robot.command((0.0, -speed), 0.0)
        contacts = [robot.advance(k * p.dt, p.dt)[0] for k in range(12)]
        assert contacts[0] is False and contacts[-1] is True
        assert w.tip[1] == pytest.approx(0.0, abs=0.2)  # on the surface, not through it
        assert math.isclose(robot.true_pose()[1], w.tip[1] * p.unit)
    finally:
        w.close()


# -- the edges the mutation run found untested --------------------------------------------------


def test_a_base_at_rest_stays_there_and_both_axes_follow_the_lag():
    base = BaseDynamics(SimSettings(tau=0.02), 0)
    assert base.step(0.1, 0.1) == (0.0, 0.0)  # no command: no motion
    tau = 0.02
    base.command((1.2, -0.6), 0.0)  # diagonal: each axis follows the same closed form
    t, dt = 0.0, 1e-3
    for _ in range(50):
        t += dt
        vx, vy = base.step(t, dt)
    k = 1 - math.exp(-t / tau)
    assert (vx, vy) == pytest.approx((1.2 * k, -0.6 * k), rel=1e-9)


def test_the_limits_hold_on_the_velocity_vector_not_per_axis():
    # an acceleration limit below 1 m/s^2 applies too; diagonally it bounds |dv|
    base = BaseDynamics(SimSettings(max_accel=0.5), 0)
    base.command((3.0, 4.0), 0.0)
    v = base.step(0.1, 0.1)
    assert math.hypot(*v) == pytest.approx(0.05) and v[0] / v[1] == pytest.approx(0.75)
    base = BaseDynamics(SimSettings(speed_limit=1.0), 0)
    base.command((3.0, 4.0), 0.0)
    v = base.step(0.1, 0.1)
    assert v == pytest.approx((0.6, 0.8))  # speed 1, the direction kept


def test_odometry_noise_is_the_seeds_normal_draws_on_each_axis():
    base = BaseDynamics(SimSettings(pose_noise=0.01), 7)
    g = np.random.default_rng(7)
    for pose in ([1.0, 2.0], [3.0, -1.0]):
        want = np.asarray(pose) + g.normal(0.0, 0.01, size=2)
        np.testing.assert_array_equal(base.odometry(pose), want)
    exact = BaseDynamics(SimSettings(), 7).odometry([1, 2])
    assert exact.dtype == float and exact.tolist() == [1.0, 2.0]


def test_a_realistic_maze_robot_moves_by_its_velocity_after_its_latency(maze):
    s = SimSettings(dynamics="realistic", substeps=10, latency=0.05)
    robot = RealisticRobot(maze, s, 0)
    maze.reset(options={"start": (0.5, 0.5)})
    robot.command((0.0, 1.0), 0.0)  # 1 m/s north, in effect from t = 0.05
    contact, moved = robot.advance(0.0, 0.1)
    assert not contact and moved == pytest.approx(0.05)  # half the period at 1 m/s
    contact, moved = robot.advance(0.1, 0.1)
    assert moved == pytest.approx(0.1)
    assert maze.pos == pytest.approx([0.5, 0.5 + 0.15 / maze.unit])


def test_a_contact_early_in_a_period_is_reported_even_if_the_end_is_free(maze):
    s = SimSettings(dynamics="realistic", substeps=10, latency=0.05)
    robot = RealisticRobot(maze, s, 0)
    maze.reset(options={"start": (0.5, 0.5)})
    maze._y = 0.26  # 0.01 units from touching the outer wall at y = 0
    robot.base.target = (0.0, -1.0)  # pressing south into it
    robot.command((0.0, 1.0), 0.0)  # then north, from t = 0.05
    contact, _ = robot.advance(0.0, 0.1)
    assert contact


def test_the_realistic_observation_is_the_noisy_pose_and_the_asked_ring(maze):
    robot = RealisticRobot(maze, SimSettings(dynamics="realistic", pose_noise=0.01), 3)
    maze.reset(options={"start": (0.5, 0.5)})
    g = np.random.default_rng(3)
    obs = robot.observation(scan=True)
    np.testing.assert_array_equal(obs["pose"], np.array([0.25, 0.25]) + g.normal(0, 0.01, 2))
    np.testing.assert_array_equal(robot.true_pose(), [0.25, 0.25])
    ring = obs["ranges"].copy()
    maze.glide(2.0, 0.0)
    assert (robot.observation(scan=False)["ranges"] == ring).all()
    assert not (robot.observation(scan=True)["ranges"] == ring).all()


def test_a_realistic_peg_pushes_once_per_physics_step():
    p = WorldParams.from_file(CONFIG / "peg_in_hole.yaml")
    w = make_world(p)
    try:
        robot = RealisticRobot(w, SimSettings(dynamics="realistic", latency=0.02), 0)
        w.reset(options={"start": (20.0, 10.0)})
        v = 1.0 * w.unit / p.dt  # one unit per physics step, up
        robot.command((0.0, v), 0.0)
        contact, moved = robot.advance(0.0, 0.1)  # 10 physics steps, the first 2 waiting
        assert not contact and moved == pytest.approx(8 * w.unit)
        contact, moved = robot.advance(0.1, p.dt)  # a period of one physics step
        assert moved == pytest.approx(w.unit)
        obs = robot.observation(scan=False)
        assert set(obs) == {"pose", "wrench", "depth"}
        # pressed into the surface, then lifted (from t = 0.3): the contact is reported
        w.reset(options={"start": (20.0, 0.5)})
        robot.reset()
        robot.base.target = (0.0, -v)
        robot.command((0.0, v), 0.28)  # in effect from 0.3: lifted over the period's last half
        contact, _ = robot.advance(0.25, 0.1)
        assert contact and not w.touching
    finally:
        w.close()


def test_realistic_moves_east_too_and_the_speed_limit_scales_both_axes(maze):
    robot = RealisticRobot(maze, SimSettings(dynamics="realistic", substeps=10), 0)
    maze.reset(options={"start": (0.5, 0.5)})
    robot.command((1.0, 0.0), 0.0)  # east at 1 m/s over one period of 0.1 s
    contact, moved = robot.advance(0.0, 0.1)
    assert maze.pos == pytest.approx([0.5 + 0.1 / maze.unit, 0.5]) and moved == pytest.approx(0.1)
    base = BaseDynamics(SimSettings(speed_limit=2.0), 0)
    base.command((3.0, 4.0), 0.0)
    assert base.step(0.1, 0.1) == pytest.approx((1.2, 1.6))
    p = WorldParams.from_file(CONFIG / "peg_in_hole.yaml")
    w = make_world(p)
    try:
        r = RealisticRobot(w, SimSettings(dynamics="realistic"), 0)
        w.reset(options={"start": (20.0, 10.0)})
        r.command((1.0 * w.unit / p.dt, 0.0), 0.0)  # a unit per physics step, east
        r.advance(0.0, 0.05)
        assert w.tip == pytest.approx([25.0, 10.0])
    finally:
        w.close()


# -- a differential base (base: differential) ----------------------------------------------------


def diff_settings(**kw) -> SimSettings:
    return SimSettings(dynamics="realistic", base="differential", **kw)


def test_a_holonomic_base_takes_the_planar_part_of_a_three_number_command():
    base = BaseDynamics(SimSettings(), 0)
    base.command((1.0, 2.0, 5.0), 0.0)  # angular.z: not a holonomic base's business
    assert base.step(0.1, 0.1) == (1.0, 2.0)


def test_a_differential_base_lags_on_both_rates_within_its_limits_and_ignores_linear_y():
    """Speed and turn rate follow the closed form of a first-order lag; each obeys its own
    acceleration and its own limit; linear.y never moves it."""
    from sim_bridge.diff_base import DiffBaseDynamics

    tau, dt = 0.05, 1e-4
    base = DiffBaseDynamics(diff_settings(tau=tau))
    base.command((0.8, 3.0, -1.2), 0.0)
    vs, ws = [], []
    for k in range(1, 2001):
        v, w = base.step(k * dt, dt)
        vs.append(v), ws.append(w)
    ts = dt * np.arange(1, 2001)
    np.testing.assert_allclose(vs, 0.8 * (1 - np.exp(-ts / tau)), atol=1e-9)
    np.testing.assert_allclose(ws, -1.2 * (1 - np.exp(-ts / tau)), atol=1e-9)
    lim = DiffBaseDynamics(diff_settings(max_accel=1.0, max_angular_accel=2.0,
                                         speed_limit=0.5, angular_speed_limit=0.7))  # fmt: skip
    lim.command((2.0, 0.0, 5.0), 0.0)
    out = np.array([lim.step(k * 0.01, 0.01) for k in range(1, 200)])
    assert np.diff(out[:, 0], prepend=0).max() <= 1.0 * 0.01 + 1e-12
    assert np.diff(out[:, 1], prepend=0).max() <= 2.0 * 0.01 + 1e-12
    assert out[:, 0].max() == pytest.approx(0.5) and out[:, 1].max() == pytest.approx(0.7)


def test_a_differential_robot_drives_along_its_heading_and_turns_in_place(maze):
    """Heading east at 0.5 m/s for 0.4 s: 0.2 m east; turning at 1 rad/s for 0.5 s: 0.5 rad
    turned, no translation; its odometry (no slip) says the same; the ring of beams is the
    world's at the true position."""
    from sim_bridge.diff_base import DiffRobot

    maze.reset(options={"start": (1.5, 1.5)})
    robot = DiffRobot(maze, diff_settings(substeps=10), 0)
    robot.yaw = 0.0
    robot.odo[:] = (*robot.true_pose(), 0.0)
    robot.command((0.5, 0.9, 0.0), 0.0)  # linear.y 0.9: ignored
    for k in range(4):
        robot.advance(0.1 * k, 0.1)
    x0 = 1.5 * maze.unit
    assert robot.true_pose() == pytest.approx([x0 + 0.2, x0], abs=1e-9)
    robot.command((0.0, 0.0, 1.0), 0.4)
    for k in range(4, 9):
        robot.advance(0.1 * k, 0.1)
    assert robot.true_yaw() == pytest.approx(0.5, abs=1e-9)
    assert robot.true_pose() == pytest.approx([x0 + 0.2, x0], abs=1e-9)
    obs = robot.observation(scan=True)
    assert obs["pose"] == pytest.approx(robot.true_pose()) and obs["yaw"] == pytest.approx(0.5)


def test_wheel_slip_makes_the_odometry_drift_and_a_wall_stall_is_counted(maze):
    """With 5 % slip the truth moves (1 + e) times what the encoders count, so after a long
    drive the odometry is off the truth by about what e says; pressed into a wall the wheels
    stall: the odometry stands still with the truth."""
    from sim_bridge.diff_base import DiffRobot

    maze.reset(options={"start": (0.5, 1.5)})
    robot = DiffRobot(maze, diff_settings(slip_noise=0.05), 2)
    robot.yaw = 0.0
    robot.odo[:] = (*robot.true_pose(), 0.0)
    robot.command((0.5, 0.0, 0.0), 0.0)
    robot.advance(0.0, 0.1)
    truth = robot.true_pose()[0] - 0.5 * maze.unit
    e_v, _ = np.random.default_rng(2).normal(0.0, 0.05, 2)  # the period's slip, drawn first
    assert abs(e_v) > 1e-3 and truth == pytest.approx(0.05 * (1 + e_v), abs=1e-9)
    assert robot.odo[0] - 0.5 * maze.unit == pytest.approx(0.05, abs=1e-9)  # encoders: 0.05 m
    # a wall: west of the start, the outer wall at x = 0
    maze.reset(options={"start": (0.5, 1.5)})
    wall = DiffRobot(maze, diff_settings(), 0)
    wall.yaw = math.pi
    wall.odo[:] = (*wall.true_pose(), math.pi)
    wall.command((0.5, 0.0, 0.0), 0.0)
    contacts = [wall.advance(0.1 * k, 0.1)[0] for k in range(20)]
    assert any(contacts)
    assert wall.odo[0] == pytest.approx(wall.true_pose()[0], abs=1e-9)  # it counted the stop


def test_a_reset_puts_the_base_down_at_rest_with_a_heading_of_its_own_stream(maze):
    """Headings come from a stream apart from the slip's: the same headings whatever the
    noise drew in between; the odometry restarts at the truth."""
    from sim_bridge.diff_base import DiffRobot

    quiet = DiffRobot(maze, diff_settings(), 5)
    noisy = DiffRobot(maze, diff_settings(slip_noise=0.1, pose_noise=0.01), 5)
    hq, hn = [quiet.yaw], [noisy.yaw]
    for _ in range(3):
        noisy.command((0.3, 0.0, 0.2), 0.0)
        noisy.advance(0.0, 0.1)
        noisy.observation(False)
        quiet.reset(), noisy.reset()
        hq.append(quiet.yaw), hn.append(noisy.yaw)
    assert hq == hn and len(set(hq)) == 4
    assert noisy.odo[:2] == pytest.approx(noisy.true_pose()) and noisy.base.v == (0.0, 0.0)
    with pytest.raises(ValueError, match="needs a maze world"):
        DiffRobot(object(), diff_settings(), 0)


def test_wheel_slip_makes_the_odometry_heading_drift_as_configured(maze):
    """Turning in place with 5 % slip: over a period the base turns (1 + e_w) times what its
    encoders count, e_w the period's second draw (the first is the forward slip); so the
    odometry's heading falls behind (or ahead of) the truth by e_w / (1 + e_w) of the turn,
    and over many periods it drifts (a straight drive would show nothing of it)."""
    from sim_bridge.diff_base import DiffRobot

    maze.reset(options={"start": (1.5, 1.5)})
    robot = DiffRobot(maze, diff_settings(slip_noise=0.05), 4)
    robot.yaw = 0.0
    robot.odo[:] = (*robot.true_pose(), 0.0)
    robot.command((0.0, 0.0, 1.0), 0.0)
    draws = np.random.default_rng(4)
    drift = 0.0
    for k in range(10):
        truth0, odo0 = robot.yaw, float(robot.odo[2])
        robot.advance(0.1 * k, 0.1)
        _, e_w = draws.normal(0.0, 0.05, 2)
        turned, counted = wrap(robot.yaw - truth0), wrap(robot.odo[2] - odo0)
        assert counted > 0.05 and turned == pytest.approx(counted * (1 + e_w), rel=1e-9)
        drift += turned - counted
    assert abs(drift) > 1e-3 and wrap(robot.yaw - robot.odo[2]) == pytest.approx(drift, abs=1e-9)
