"""Moves on a differential base (turn in place, then drive) and the stop before a wall, against a
unicycle integrated here and scans built by hand (no ROS): what each phase commands, how each
ends, and what the learner is told."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from tdavq_ros.training.motion import (
    BLOCKED,
    OBSTACLE,
    REACHED,
    STOP,
    TIMEOUT,
    TURN_BLOCKED,
    DiffMove,
    Lattice,
    Motion,
    Move,
    MoveLimits,
    wrap,
)
from tdavq_ros.training.motion.scan import Scan
from tdavq_ros.training.settings import PlannerSettings

STEP, T = 0.5, 0.02  # a task step of 0.5 m, a 50 Hz control period
COMPASS = [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)]  # N, E, S, W


def limits(**kw) -> MoveLimits:
    base = {"drive": "differential", "speed": 0.5}
    return MoveLimits.of(PlannerSettings(**{**base, **kw}), STEP, T)


class Unicycle:
    """A base that follows (linear.x, angular.z) with a first-order lag ``tau`` on both, in
    substeps; ``turns`` False: wedged, it cannot turn; ``wall_x``: a wall that stops it."""

    def __init__(self, x=0.0, y=0.0, yaw=0.0, tau=0.0, turns=True, wall_x=None):
        self.x, self.y, self.yaw = x, y, yaw
        self.v = self.w = 0.0
        self.tau, self.turns, self.wall_x = tau, turns, wall_x
        self.sideways = 0.0  # the largest |linear.y| it was ever sent

    def step(self, cmd, dt, n=20):
        self.sideways = max(self.sideways, abs(cmd[1]))
        h = dt / n
        k = 1.0 - math.exp(-h / self.tau) if self.tau else 1.0
        for _ in range(n):
            self.v += (cmd[0] - self.v) * k
            self.w += (cmd[2] - self.w) * k
            if self.turns:
                self.yaw = wrap(self.yaw + self.w * h)
            x = self.x + self.v * math.cos(self.yaw) * h
            if self.wall_x is None or x <= self.wall_x:  # a wall stops it (no sliding)
                self.x = x
                self.y += self.v * math.sin(self.yaw) * h

    def pose(self):
        return np.array([self.x, self.y, self.yaw])


def drive(motion: Motion, robot: Unicycle, action: int, t0: float = 1.0, ticks: int = 2000,
          scan=None):  # fmt: skip
    """Start ``action``'s move where the robot is and tick it until it ends: (outcome, time,
    commands)."""
    v = motion.start(action, robot.pose(), t0, scan)
    cmds = [v]
    t = t0
    for _ in range(ticks):
        robot.step(v, T)
        t += T
        out = motion.move.observe(robot.pose(), t, None, scan)
        if out is not None:
            return out, t, cmds
        v = motion.command(t)
        cmds.append(v)
    return None, t, cmds


def test_a_move_turns_in_place_towards_the_heading_then_drives_along_it():
    """East-facing, told to go north: angular.z only until the heading is within
    rotate_to_heading_min_angle, then forward speed with a correction; never linear.y; it ends
    reached at 0.9 of a step north, close to the line it was sent along."""
    lim = limits()
    m, robot = Motion(lim, COMPASS), Unicycle(1.0, 1.0, 0.0)
    out, t, cmds = drive(m, robot, 0)
    assert out == REACHED
    assert robot.sideways == 0.0
    turn = [c for c in cmds if c[0] == 0.0]
    assert turn and all(c[2] > 0 for c in turn)  # towards the left (across the seam: below)
    first_drive = len(turn)
    assert all(c[0] == pytest.approx(0.5) for c in cmds[first_drive:])
    assert cmds[:first_drive] == turn  # the turn comes first, then only the drive
    assert max(abs(c[2]) for c in cmds) <= lim.angular_speed + 1e-12
    assert robot.y - 1.0 == pytest.approx(0.9 * STEP, abs=0.5 * T)  # stopped at reach
    assert abs(robot.x - 1.0) < 0.02  # on the line
    d = m.move
    # the turn's time: a quarter turn at up to 1.8 rad/s, slowing down to stop at the heading
    assert d.t_drive - d.t0 == pytest.approx(first_drive * T)
    assert math.pi / 2 / 1.8 < d.t_drive - d.t0 < 2.0


def test_a_heading_within_the_min_angle_drives_at_once_and_steers_back_to_its_line():
    """0.08 rad off north (below 0.1): no turn; pure pursuit steers the base back towards the
    line through its start, so it ends beside that line by less than the heading error alone
    would have put it (0.08 * 0.45 m = 3.6 cm)."""
    m, robot = Motion(limits(), COMPASS), Unicycle(1.0, 1.0, math.pi / 2 + 0.08)
    out, t, cmds = drive(m, robot, 0)
    assert out == REACHED and cmds[0][0] == pytest.approx(0.5)
    assert m.move.t_drive == m.move.t0  # no turn
    assert cmds[0][2] < 0  # heading west of north: steer right
    assert abs(robot.x - 1.0) < 0.02


@pytest.mark.parametrize("reversing, want_turn", [(False, True), (True, False)])
def test_a_heading_behind_is_driven_backwards_with_allow_reversing(reversing, want_turn):
    """Facing east, told to go west: a half turn, or (allow_reversing) none and a negative
    linear.x; either way it ends reached 0.9 of a step west."""
    m = Motion(limits(allow_reversing=reversing), COMPASS)
    robot = Unicycle(2.0, 1.0, 0.0)
    out, t, cmds = drive(m, robot, 3)
    assert out == REACHED
    assert (m.move.t_drive > m.move.t0) == want_turn
    assert robot.x == pytest.approx(2.0 - 0.9 * STEP, abs=0.02)
    speeds = {round(c[0], 9) for c in cmds} - {0.0}
    assert speeds == ({-0.5} if reversing else {0.5})


def test_a_turn_that_makes_no_progress_ends_turn_blocked_after_its_window():
    """A wedged base: it never turns; the move ends turn_blocked once the turn's window (3
    quarter turns at 1.8 rad/s, since stall_time is automatic) has passed, never as a bump."""
    lim = limits()
    assert lim.turn_stall_time == pytest.approx(3 * (math.pi / 2) / 1.8)
    m, robot = Motion(lim, COMPASS), Unicycle(1.0, 1.0, 0.0, turns=False)
    out, t, _ = drive(m, robot, 0)
    assert out == TURN_BLOCKED
    first = math.ceil(lim.turn_stall_time * (1 - 1e-9) / T - 1e-9) * T  # the first pose past it
    assert t - 1.0 == pytest.approx(first, abs=1e-9)


def test_a_slow_turn_is_not_blocked_and_a_drive_into_a_wall_is_blocked_from_its_own_start():
    """A base with a 0.3 s lag turns slowly but turns: the turn completes (over a second). It
    then faces a wall it touches and never gets going: blocked three halt_times (1.5 s) after
    the drive began (HALT_LAG), or with halt_time 0 stall_time (3 move times) after it; not
    after the move began (the turn's poses, which never moved, are not the drive's window)."""
    from tdavq_ros.training.motion.move import HALT_LAG

    for halt, window in ((0.5, HALT_LAG * 0.5), (0.0, None)):
        lim = limits(halt_time=halt)
        m = Motion(lim, COMPASS)
        robot = Unicycle(1.0, 1.0, math.pi / 2, tau=0.3, wall_x=1.0)
        out, t, _ = drive(m, robot, 1)  # east: a quarter turn, then the wall
        assert out == BLOCKED
        d = m.move
        assert d.t_drive - d.t0 > 1.0  # it turned, slowly
        want = window if window is not None else lim.stall_time
        assert t - d.t_drive == pytest.approx(want, abs=T + 1e-9), halt
        assert robot.x == 1.0


def test_the_timeout_counts_from_the_move_start_and_covers_the_turn():
    lim = limits()
    assert lim.step_timeout == pytest.approx(10 * STEP / 0.5 + math.pi / 1.8)
    m = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 5.0, lim)
    assert m.timed_out(5.0 + lim.step_timeout * (1 - 1e-9) - 1e-6) is None
    assert m.timed_out(5.0 + lim.step_timeout) == TIMEOUT
    holo = MoveLimits.of(PlannerSettings(speed=0.5), STEP, T)
    assert holo.step_timeout == pytest.approx(10 * STEP / 0.5)  # no turn for a holonomic base


def test_angular_z_ramps_within_max_angular_accel_and_stops_at_the_heading():
    """Every change of angular.z is at most max_angular_accel * dt; the turn's rate follows
    min(1.8, sqrt(2 a |error|), |error| / period), so an ideal base meets the heading without
    passing it by more than the min angle."""
    lim = limits(max_angular_accel=3.2)
    m, robot = Motion(lim, COMPASS), Unicycle(0.0, 0.0, 0.0)
    out, t, cmds = drive(m, robot, 2)  # south: a quarter turn clockwise
    assert out == REACHED
    w = [c[2] for c in cmds]
    assert abs(w[0]) <= 3.2 * 1.0  # the first: 1 s after the motion's clock began at 0
    assert max(abs(b - a) for a, b in itertools.pairwise(w)) <= 3.2 * T + 1e-12
    assert min(w) >= -1.8 - 1e-12
    assert abs(wrap(robot.yaw + math.pi / 2)) < 0.1


def test_a_move_stops_before_a_wall_its_scan_shows_and_starts_none_into_one():
    """A scan with a wall 0.3 m ahead of a holonomic move: with stop_distance 0.35 the move
    ends as an obstacle at once (Motion.start says so, nothing is commanded); with 0.2 it moves
    until the wall is 0.2 m off. A differential move turns first and checks before its first
    forward command."""
    wall_east = Scan(-math.pi, math.radians(1), 0.05, 10.0,
                     [0.3 / math.cos(math.radians(a)) if abs(a) < 60 else math.inf
                      for a in range(-180, 180)])  # fmt: skip
    holo = MoveLimits.of(PlannerSettings(stop_distance=0.35, robot_radius=0.15), STEP, T)
    m = Motion(holo, COMPASS)
    assert m.start(1, np.array([0.0, 0.0, 0.0]), 1.0, wall_east) == OBSTACLE
    assert m.start(0, np.array([0.0, 0.0, 0.0]), 1.0, wall_east) != OBSTACLE  # north: clear
    # a wall 0.6 m off: beyond stop_distance, but within robot_radius of where a 0.5 m move
    # would end, so the move never starts; 0.7 m off leaves room and it starts
    for wall, want in ((0.6, True), (0.7, False)):
        sc = Scan(-0.1, 0.1, 0.05, 10.0, [wall] * 3)
        got = Motion(holo, COMPASS).start(1, np.array([0.0, 0.0, 0.0]), 1.0, sc)
        assert (got == OBSTACLE) == want, wall
    near = MoveLimits.of(PlannerSettings(speed=0.5, stop_distance=0.2, robot_radius=0.15),
                         STEP, T)  # fmt: skip
    m = Move(1, (1.0, 0.0), (0.0, 0.0, 0.0), 0.0, near)
    scan_at = lambda x: Scan(-0.1, 0.1, 0.05, 10.0, [0.3 - x] * 3)  # noqa: E731
    for k in range(1, 30):
        x = 0.01 * k
        out = m.observe((x, 0.0, 0.0), k * T, None, scan_at(x))
        if out is not None:
            break
    assert out == OBSTACLE and x == pytest.approx(0.1)
    # the scan turns with the base: facing north, the wall ahead of it is north of it
    diff = limits(stop_distance=0.35, robot_radius=0.15)
    dm = Motion(diff, COMPASS)
    robot = Unicycle(0.0, 0.0, math.pi)  # facing west; the wall is ahead of it once it faces north
    v = dm.start(0, robot.pose(), 1.0, wall_east)
    assert v != OBSTACLE and v[0] == 0.0  # it turns first: nothing in a turn's way
    out, t, cmds = drive(dm, robot, 0, scan=wall_east)
    assert out == OBSTACLE and all(c[0] == 0.0 for c in cmds)  # never drove


@pytest.mark.parametrize("direction", [0.0, 0.5, -1.2, math.pi])
def test_the_path_ahead_is_the_nearest_return_within_the_radius_of_the_line(direction):
    """Against a brute force over the beams: valid returns only (REP 117: -inf is an object
    nearer than range_min, +inf / NaN / out of range no return)."""
    rng = np.random.default_rng(1)
    n = 360
    ranges = rng.uniform(0.05, 3.0, n)
    ranges[::17] = np.inf
    ranges[5::23] = np.nan
    ranges[9::31] = 0.0  # below range_min: a driver's "no return"
    ranges[3::41] = -np.inf
    amin, inc, rmin, rmax = -math.pi, 2 * math.pi / n, 0.1, 2.5
    scan = Scan(amin, inc, rmin, rmax, ranges)
    best = math.inf
    for i, r in enumerate(ranges):
        if r == -np.inf:
            r = rmin
        if not (np.isfinite(r) and rmin <= r <= rmax):
            continue
        a = amin + i * inc - direction
        fwd, side = r * math.cos(a), r * math.sin(a)
        if fwd > 0 and abs(side) <= 0.2:
            best = min(best, fwd)
    assert scan.ahead(direction, 0.2) == pytest.approx(best)
    empty = Scan(0.0, 0.1, 0.1, 2.0, [math.nan] * 10)
    assert empty.ahead(direction, 0.2) == math.inf and len(empty) == 0
    garbage = Scan(math.nan, 0.1, 0.1, 2.0, [1.0] * 10)
    assert garbage.ahead(direction, 5.0) == math.inf


def test_motion_commands_are_three_numbers_and_stop_is_zero():
    m = Motion(limits(), COMPASS)
    assert m.stop() == STOP == (0.0, 0.0, 0.0)
    v = m.start(1, np.array([0.0, 0.0, math.pi / 2]), 1.0)  # facing north, told east
    assert len(v) == 3 and v[0] == 0.0 and v[1] == 0.0 and v[2] < 0


# -- lattice moves: to the lattice point one step on, and back to the start when blocked ------


def test_a_lattice_target_is_the_lattice_point_nearest_one_step_on():
    from tdavq_ros.training.motion import Lattice, lattice_target

    lat = Lattice.through((0.25, 0.25), 0.5)  # the trial's first pose; points 0.5 m apart
    assert lat == (0.0, 0.0, 0.5)  # from (0, 0), half a step in: where the mazes put them
    assert lattice_target((0.25, 0.25), (0.0, 1.0), lat) == (0.25, 0.75)
    # coasted 0.15 m past a point, and 0.1 m beside its column: the next point up the column
    assert lattice_target((0.35, 0.9), (0.0, 1.0), lat) == pytest.approx((0.25, 1.25))
    # 0.3 m past a point: one step on lies nearer the second point up than the first
    assert lattice_target((0.25, 0.55), (0.0, 1.0), lat) == pytest.approx((0.25, 1.25))
    assert lattice_target((0.25, 0.45), (0.0, 1.0), lat) == pytest.approx((0.25, 0.75))
    # points are the very floats a world computes: origin + step * (i + 1/2)
    odd = Lattice(-10.025, 3.1, 0.5)
    assert odd.nearest(-7.6, 4.0) == (-10.025 + 0.5 * (4 + 0.5), 3.1 + 0.5 * (1 + 0.5))


class Holonomic:
    """A base that moves at the commanded planar velocity, lagging by ``tau``; ``wall_y``: a
    wall that stops it."""

    def __init__(self, x, y, tau=0.0, wall_y=None, stuck=False):
        self.x, self.y, self.tau, self.wall_y, self.stuck = x, y, tau, wall_y, stuck
        self.v = [0.0, 0.0]

    def step(self, cmd, dt, n=20):
        h = dt / n
        k = 1.0 - math.exp(-h / self.tau) if self.tau else 1.0
        for _ in range(n):
            self.v = [self.v[0] + (cmd[0] - self.v[0]) * k, self.v[1] + (cmd[1] - self.v[1]) * k]
            y = self.y + self.v[1] * h
            if self.stuck or (self.wall_y is not None and y > self.wall_y):
                continue
            self.x, self.y = self.x + self.v[0] * h, y

    def pose(self):
        return np.array([self.x, self.y, 0.0])


def holo_limits(**kw) -> MoveLimits:
    return MoveLimits.of(PlannerSettings(**{"speed": 0.5, **kw}), STEP, T, lattice=True)


def test_a_lattice_move_ends_at_its_target_and_a_blocked_one_backs_up_to_its_start():
    """Towards a lattice point 0.35 m off (it began past one): reached there, not a step on.
    Into a wall 0.2 m up: blocked, told only once the base is back within 0.05 m of where the
    move began, its commands pointing back meanwhile; without lattice moves, at the wall."""
    lim = holo_limits()
    anchor = Lattice.through((0.25, 0.25), STEP)
    m, robot = Motion(lim, COMPASS), Holonomic(0.25, 0.4)
    out, t, _ = drive_with(m, robot, 0, anchor)
    assert out == REACHED and robot.y == pytest.approx(0.75, abs=0.05 + 0.5 * T)
    m, robot = Motion(lim, COMPASS), Holonomic(0.25, 0.25, wall_y=0.45)
    out, t, cmds = drive_with(m, robot, 0, anchor)
    assert out == BLOCKED and math.hypot(robot.x - 0.25, robot.y - 0.25) <= 0.05
    assert any(c[1] < 0 for c in cmds)  # it came back south
    assert m.move.progress == pytest.approx(0.4, abs=0.03)  # how far it got: to the wall
    plain = Motion(MoveLimits.of(PlannerSettings(speed=0.5), STEP, T), COMPASS)
    robot = Holonomic(0.25, 0.25, wall_y=0.45)
    out, t, cmds = drive_with(plain, robot, 0, None)
    assert out == BLOCKED and robot.y == pytest.approx(0.45, abs=1e-3)
    # a base that cannot move back either: the outcome after another step_timeout
    m, robot = Motion(lim, COMPASS), Holonomic(0.25, 0.25, wall_y=0.45)
    m.start(0, robot.pose(), 1.0, None, anchor)
    t = 1.0
    for _ in range(2000):
        v = m.command(t)
        robot.step(v, T)
        t += T
        if m.move.backing:
            robot.stuck = True
        out = m.move.observe(robot.pose(), t)
        if out is not None:
            break
    assert out == BLOCKED and t - m.move.t_back == pytest.approx(lim.step_timeout, abs=T)


def test_a_differential_move_backs_up_in_reverse_without_turning():
    lim = limits()
    lim = MoveLimits(**{**lim.__dict__, "back_up": True})
    m = Motion(lim, COMPASS)
    robot = Unicycle(1.0, 1.0, math.pi / 2, wall_x=None)
    robot.wall_y = 1.2
    step = robot.step

    def walled(cmd, dt, n=20):  # a wall 0.2 m north
        y0 = robot.y
        step(cmd, dt, n)
        robot.y = min(robot.y, 1.2) if y0 <= 1.2 else robot.y

    robot.step = walled
    out, t, cmds = drive(m, robot, 0)
    assert out == BLOCKED and abs(robot.y - 1.0) <= 0.05
    backing = [c for c in cmds if c[0] < 0]
    assert backing and all(c[0] == pytest.approx(-0.5) for c in backing)
    assert abs(wrap(robot.yaw - math.pi / 2)) < 0.1  # still facing north: no turn


def drive_with(motion, robot, action, anchor, t0=1.0, ticks=3000):
    v = motion.start(action, robot.pose(), t0, None, anchor)
    cmds, t = [v], t0
    for _ in range(ticks):
        robot.step(v, T)
        t += T
        out = motion.move.observe(robot.pose(), t)
        if out is not None:
            return out, t, cmds
        v = motion.command(t)
        cmds.append(v)
    return None, t, cmds


def test_an_approach_slows_the_base_in_proportion_to_what_is_left_not_below_its_floor():
    """approach_velocity_scaling_dist 0.25 m: full speed until 0.25 m from the end, then speed
    x left / 0.25, never below min_approach_linear_velocity; a base that brakes at 1 m/s^2
    then ends its move past the end by the little it coasts from the slow speed, where at full
    speed it coasts 0.125 m."""
    lim = holo_limits(approach_velocity_scaling_dist=0.25, min_approach_linear_velocity=0.05)
    m = Move(1, (1.0, 0.0), (0.0, 0.0, 0.0), 0.0, lim, target=(0.5, 0.0))
    for x, want in ((0.0, 0.5), (0.25, 0.5), (0.375, 0.25), (0.45, 0.1), (0.499, 0.05)):
        m.observe((x, 0.0, 0.0), 1.0)
        assert m.target()[0] == pytest.approx(want), x
    off = Move(1, (1.0, 0.0), (0.0, 0.0, 0.0), 0.0, holo_limits(), target=(0.5, 0.0))
    off.observe((0.45, 0.0, 0.0), 1.0)
    assert off.target()[0] == pytest.approx(0.5)

    def overshoot(lim):
        """Where a base braking at 1 m/s^2 comes to rest after the move ends (m past 0.5)."""
        motion, v, x, t = Motion(lim, COMPASS), 0.0, 0.0, 0.0
        cmd = motion.start(1, np.array([x, 0.0, 0.0]), t, None, Lattice.through((0.0, 0.0), STEP))
        while True:
            v = min(cmd[0], v + 0.02) if cmd[0] > v else max(cmd[0], v - 0.02)  # 1 m/s^2
            x += v * T
            t += T
            if motion.move.observe((x, 0.0, 0.0), t) is not None:
                break
            cmd = motion.command(t)
        while v > 0:
            v = max(0.0, v - 0.02)
            x += v * T
        return x - 0.5

    assert overshoot(holo_limits()) > 0.07
    assert overshoot(lim) < 0.01


def test_a_base_sliding_along_the_wall_it_pushes_into_is_blocked():
    """Told north into a wall, the base slides east along it at 0.2 m/s (a heading a little
    off): it moves, but makes no progress north, so it is blocked stall_time after it began;
    one still moving south at 0.2 m/s (a reversal's momentum) is moving, not blocked."""
    lim = MoveLimits.of(PlannerSettings(speed=0.5, stall_time=0.5), STEP, T)  # no back-up
    for vx, vy, want in ((0.2, 0.0, BLOCKED), (0.0, -0.2, None)):
        m = Move(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim)
        out, k = None, 0
        for k in range(1, 26):  # 0.5 s at 50 Hz
            out = m.observe((vx * k * T, vy * k * T, 0.0), k * T)
            if out is not None:
                break
        assert out == want, (vx, vy)
        if want is not None:
            assert k * T == pytest.approx(0.5)


# -- each command against a formula computed here (the motion area's mutation run) ----------


def pursuit(px, py, x, y, h, v, wmax):
    """Pure pursuit from (x, y) heading h to the point (px, py): v 2 y_l / d^2, clamped."""
    c, s = math.cos(h), math.sin(h)
    lx, ly = (px - x) * c + (py - y) * s, -(px - x) * s + (py - y) * c
    return min(max(v * 2 * ly / (lx * lx + ly * ly), -wmax), wmax)


@pytest.mark.parametrize("reverse", [False, True])
def test_a_differential_drive_command_pursues_a_point_half_a_step_along_its_line(reverse):
    """From a start off the lattice to a lattice target off the compass line: the move faces
    the line to the target (or, reversing, its back), and in the drive phase commands
    (sign x speed, 0, pure pursuit of the point half a step beyond the robot's projection on
    that line); backing up, (-sign x speed, 0, pursuit of the start, heading reversed)."""
    rng = np.random.default_rng(4)
    lim = limits(allow_reversing=reverse)
    start, target = np.array([1.1, 0.9]), (1.6, 1.0)  # east, and 0.1 m up
    yaw0 = math.pi if reverse else 0.05  # reversing: facing west, told east
    m = DiffMove(1, (1.0, 0.0), (*start, yaw0), 0.0, lim, target)
    line = (np.array(target) - start) / np.linalg.norm(np.array(target) - start)
    heading = math.atan2(line[1], line[0])
    assert m.path_heading() == pytest.approx(heading)
    assert m.face == pytest.approx(wrap(heading + (math.pi if reverse else 0.0)))
    assert m.sign == (-1.0 if reverse else 1.0)
    for _ in range(20):
        x, y = start + line * rng.uniform(0, 0.4) + rng.normal(0, 0.03, 2)
        yaw = m.face + rng.normal(0, 0.05)
        m.turning = False
        m.observe((x, y, yaw), 1.0)
        along = (np.array([x, y]) - start) @ line
        px, py = start + line * (along + 0.5 * STEP)
        h = yaw + (math.pi if reverse else 0.0)
        v, vy, w = m.target()
        assert v == pytest.approx(m.sign * lim.speed) and vy == 0.0
        assert w == pytest.approx(pursuit(px, py, x, y, h, lim.speed, lim.angular_speed))
    m.backing = True
    v, vy, w = m.target()
    assert v == pytest.approx(-m.sign * lim.speed) and vy == 0.0
    h = m.yaw + (0.0 if reverse else math.pi)
    assert w == pytest.approx(pursuit(*start, m.x, m.y, h, lim.speed, lim.angular_speed))


def test_a_turn_slows_by_its_angular_acceleration_and_the_period():
    """Turning: angular.z = sign(err) min(rotate_to_heading_angular_vel, |err| / period,
    sqrt(2 max_angular_accel |err|)), the last term only with an acceleration set."""
    for accel in (0.0, 0.5, 3.2):
        lim = limits(max_angular_accel=accel)
        for err in (2.0, 0.8, 0.3, -0.15, -1.2):
            m = DiffMove(0, (0.0, 1.0), (0.0, 0.0, math.pi / 2 - err), 0.0, lim)
            want = min(1.8, abs(err) / T)
            if accel:
                want = min(want, math.sqrt(2 * accel * abs(err)))
            assert m.turning
            assert m.target() == pytest.approx((0.0, 0.0, math.copysign(want, err)))


def test_a_slow_steady_turn_is_not_blocked_and_a_slower_one_is():
    """The turn's window: 3 quarter turns at 1.8 rad/s (2.62 s); blocked below min_progress
    (0.1) of a quarter turn over it, a rate of 0.06 rad/s: at 0.1 rad/s the base turns on, at
    0.03 it is turn_blocked. (The seam: test_a_wedged_turn_whose_yaw_jitters_across_the_seam_
    is_blocked_on_time.) A first pose that comes only after the window gives no rate yet: not
    blocked."""
    lim = limits()
    for rate, want in ((0.1, None), (0.03, TURN_BLOCKED), (-0.1, None)):
        m = DiffMove(3, (-1.0, 0.0), (0.0, 0.0, 3.0), 0.0, lim)  # west: a slow turn across pi
        out = None
        for k in range(1, 150):
            out = m.observe((0.0, 0.0, wrap(3.0 - rate * k * T)), k * T)
            if out is not None:
                break
        assert out == want, rate
    late = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim)
    assert late.observe((0.0, 0.0, 0.0), 3.0) is None  # one sample: no slope


def test_a_holonomic_lattice_command_points_at_its_target_and_a_back_up_at_its_start():
    """Towards the target from where the robot is, at the speed (slowed within the approach);
    at the target, the direction; backing up, towards the start, stopping there; no turn."""
    lim = holo_limits(approach_velocity_scaling_dist=0.2)
    m = Move(1, (1.0, 0.0), (0.0, 0.1, 0.0), 0.0, lim, target=(0.5, 0.0))
    for x, y in ((0.0, 0.1), (0.1, 0.05), (0.35, 0.02)):
        m.observe((x, y, 0.0), 1.0)
        e = np.array([0.5 - x, 0.0 - y])
        left = e @ np.array([1.0, 0.0])
        v = 0.5 if left >= 0.2 else max(0.05, 0.5 * left / 0.2)
        assert m.remaining() == pytest.approx(left)
        assert m.target() == pytest.approx((*(v * e / np.linalg.norm(e)), 0.0))
    m.x, m.y = 0.5, 0.0  # there: the direction (a speed of the floor)
    assert m.target() == pytest.approx((0.05, 0.0, 0.0))
    m.backing, m.x, m.y = True, 0.4, 0.1
    e = np.array([0.0 - 0.4, 0.1 - 0.1])
    assert m.target() == pytest.approx((*(0.5 * e / 0.4), 0.0))
    m.x, m.y = 0.1, 0.1  # 0.1 m from home: within the approach, 0.25 m/s
    assert m.target() == pytest.approx((-0.25, 0.0, 0.0))
    m.x, m.y = 0.0, 0.1
    assert m.target() == STOP
    step = Move(0, (0.0, 1.0), (0.0, 0.0), 0.0, MoveLimits.of(PlannerSettings(speed=0.5), STEP, T))
    step.observe((0.0, 0.2), 1.0)
    assert step.remaining() == pytest.approx(0.3) and step.target() == (0.0, 0.5, 0.0)


def test_a_lattice_move_that_times_out_away_from_its_start_backs_up_and_then_says_so():
    lim = holo_limits(step_timeout=0.5)
    m = Move(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim, target=(0.0, 0.5))
    assert m.observe((0.0, 0.2, 0.0), 0.5) is None and m.backing  # timed out 0.2 m on
    assert m.result == TIMEOUT and m.t_back == 0.5
    assert m.timed_out(0.9) is None and m.timed_out(1.0) == TIMEOUT  # its own step_timeout
    assert m.observe((0.0, 0.04, 0.0), 0.7) == TIMEOUT  # home within 0.05 m


def test_a_scan_keeps_a_return_at_range_max_and_refuses_a_garbage_increment():
    sc = Scan(0.0, 0.1, 0.1, 2.0, [2.0, 2.0001])  # at range_max, and just past it
    assert len(sc) == 1 and sc.ahead(0.0, 0.05) == pytest.approx(2.0)
    assert len(Scan(0.0, math.nan, 0.1, 2.0, [1.0, 1.0])) == 0
    assert len(Scan(math.inf, 0.1, 0.1, 2.0, [1.0, 1.0])) == 0


def test_a_two_number_pose_is_read_with_a_heading_of_zero():
    """Headless poses have no yaw: a scan is then read as the world's frame."""
    holo = MoveLimits.of(PlannerSettings(stop_distance=0.35, robot_radius=0.15), STEP, T)
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, holo)
    assert m.yaw == 0.0
    ahead = Scan(-0.1, 0.1, 0.05, 10.0, [0.3] * 3)  # a wall 0.3 m along the scanner's x
    assert m.obstructed(ahead)


def test_a_differential_move_reads_its_scan_at_the_drive_start_and_while_it_drives():
    """No scan when it began (so nothing stopped it before the turn); at the drive's start a
    wall 0.55 m along its line, beyond stop_distance (0.35) but within robot_radius (0.15) of
    its end (0.5 m on): an obstacle before the first forward command. Driving, a wall that
    comes within stop_distance: an obstacle then."""
    lim = limits(stop_distance=0.35, robot_radius=0.15)
    wall = lambda d: Scan(-0.1, 0.1, 0.05, 10.0, [d] * 3)  # noqa: E731 (ahead of the scanner)
    m = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim)  # facing east, told north
    assert m.turning and m.observe((0.0, 0.0, 0.5), 0.5) is None
    assert m.observe((0.0, 0.0, math.pi / 2), 1.0, None, wall(0.55)) == OBSTACLE
    d = DiffMove(0, (0.0, 1.0), (0.0, 0.0, math.pi / 2), 0.0, lim)  # facing north: drives
    assert not d.turning and d.observe((0.0, 0.1, math.pi / 2), 0.2, None, wall(0.9)) is None
    assert d.observe((0.0, 0.2, math.pi / 2), 0.4, None, wall(0.34)) == OBSTACLE


def test_more_edges_of_a_move_each_against_a_hand_computed_value():
    """A differential move's decision names its action; reaching a lattice target 0.6 of a step
    off takes 0.6 x 0.9... of a step more; reversing from a base facing south; exactly 90
    degrees off is not behind; an asymmetric anchor; a diagonal peg move that moves along its
    direction is not stalled; the approach on a differential back-up; home counts both axes;
    a holonomic move reads a three-number pose's yaw; stop_distance 0 reads no scan; north
    moves' remaining and back-up commands."""
    from tdavq_ros.training.motion import Decision, Lattice, lattice_target

    got = []
    m = Motion(limits(), COMPASS, got.append)
    m.start(2, np.array([0.0, 0.0, -math.pi / 2]), 1.0)  # south, facing south
    m.ended(REACHED, 2.0, trial=4)
    assert got == [Decision(1.0, 2.0, 2, REACHED, 0.0, 4, 0.0)]
    # a target 0.6 step east (0.3 m): reached at 0.3 - 0.05, not at 0.45 of one step
    d = DiffMove(1, (1.0, 0.0), (0.0, 0.0, 0.0), 0.0, limits(), target=(0.3, 0.0))
    assert d.observe((0.24, 0.0, 0.0), 0.5) is None
    assert d.observe((0.26, 0.0, 0.0), 0.6) == REACHED
    # reversing: facing south, told north; facing east, told north (90 degrees: not behind)
    r = DiffMove(0, (0.0, 1.0), (0.0, 0.0, -math.pi / 2), 0.0, limits(allow_reversing=True))
    assert r.sign == -1.0 and not r.turning and r.face == pytest.approx(-math.pi / 2)
    q = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, limits(allow_reversing=True))
    assert q.sign == 1.0 and q.turning
    assert lattice_target((1.0, 0.3), (1.0, 0.0), Lattice.through((0.1, 0.3), 0.5)) == \
        pytest.approx((1.6, 0.3))  # fmt: skip
    # the peg's diagonal: along it at 0.42 m/s is progress (0.085 m of a needed 0.05 per window)
    peg = Move(1, (math.sqrt(0.5), math.sqrt(0.5)), (0.0, 0.0), 0.0,
               MoveLimits.of(PlannerSettings(speed=0.5, stall_time=0.2), STEP, T))  # fmt: skip
    for k in range(1, 12):
        out = peg.observe((0.3 * k * T, 0.3 * k * T), k * T)
    assert out is None and peg.along() == pytest.approx(0.3 * math.sqrt(2))
    # a differential back-up with the approach: slower as it nears its start
    lim = MoveLimits(**{**limits(approach_velocity_scaling_dist=0.2).__dict__, "back_up": True})
    b = DiffMove(0, (0.0, 1.0), (1.0, 2.0, math.pi / 2), 0.0, lim, target=(1.0, 2.5))
    b.backing, b.x, b.y, b.yaw = True, 1.06, 2.08, math.pi / 2  # 0.1 m from home
    assert b.target()[0] == pytest.approx(-0.5 * 0.1 / 0.2)
    b.turning = False
    b.backing, b.x, b.y = False, 1.0, 2.4  # driving, 0.1 m short of its end
    assert b.target()[0] == pytest.approx(0.5 * 0.1 / 0.2)
    hb = Move(0, (0.0, 1.0), (1.0, 2.0, 0.0), 0.0,
              holo_limits(approach_velocity_scaling_dist=0.2), target=(1.0, 2.5))  # fmt: skip
    hb.backing, hb.x, hb.y = True, 1.06, 2.08  # 0.1 m from home: half speed, towards it
    assert hb.target() == pytest.approx((-0.6 * 0.25, -0.8 * 0.25, 0.0))
    h = Move(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, holo_limits())
    h.x, h.y = 0.04, 0.0
    assert h.home()
    h.x, h.y = 0.06, 0.0
    assert not h.home()
    # a holonomic move reads the yaw of a three-number pose for its scan
    holo = MoveLimits.of(PlannerSettings(stop_distance=0.35, robot_radius=0.15), STEP, T)
    mv = Move(1, (1.0, 0.0), (0.0, 0.0, 0.0), 0.0, holo)
    mv.observe((0.01, 0.0, math.pi / 2), T)
    assert mv.yaw == pytest.approx(math.pi / 2)
    ahead = Scan(-0.1, 0.1, 0.05, 10.0, [0.3] * 3)  # 0.3 m along the scanner's x: north now
    assert not mv.obstructed(ahead)
    off = Move(1, (1.0, 0.0), (0.0, 0.0, 0.0), 0.0, holo_limits())  # stop_distance 0
    assert not off.obstructed(ahead, starting=True)
    # north moves: remaining along y, the back-up towards the start along y
    n = Move(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, holo_limits(), target=(0.1, 0.5))
    n.observe((0.02, 0.2, 0.0), 1.0)
    assert n.remaining() == pytest.approx(0.3)
    n.backing, n.x, n.y = True, 0.0, 0.3
    assert n.target() == pytest.approx((0.0, -0.5, 0.0))
    at = Move(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, holo_limits(), target=(0.0, 0.5))
    at.x, at.y = 0.0, 0.5
    assert at.target() == pytest.approx((0.0, 0.5, 0.0))


def test_the_angular_ramp_is_at_once_without_an_acceleration_and_limited_with_one():
    from tdavq_ros.training.motion.move import ramped_turn

    assert ramped_turn(1.5, 0.0, 0.1, 0.0) == 1.5
    assert ramped_turn(1.5, 0.0, 0.1, 0.5) == pytest.approx(0.05)
    assert ramped_turn(-1.5, 0.2, 0.1, 0.5) == pytest.approx(0.15)
    m = Motion(limits(max_angular_accel=0.0), COMPASS)
    v = m.start(1, np.array([0.0, 0.0, math.pi / 2]), 0.0)  # facing north, told east: at once
    assert v[2] == pytest.approx(-1.8)


def test_a_differential_move_backs_up_what_it_drove_along_its_line_and_nothing_else():
    """A slow turn that outlasts step_timeout, the base having drifted 0.1 m meanwhile (a
    skid-steer's turn in place does): the timeout at once, no back-up (it drove nothing, and a
    differential base cannot pursue a point beside it); likewise an obstacle seen at the
    drive's start after a turn that drifted 0.1 m along the line. A drive that got 0.3 m up
    the line and then timed out backs up until it is back along the line (what it drove
    undone), 0.08 m beside the start or not."""
    lim = MoveLimits(**{**limits(step_timeout=0.5).__dict__, "back_up": True})
    d = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim, target=(0.0, 0.5))
    assert d.observe((0.1, 0.1, 0.5), 0.3) is None  # turning, drifting north-east
    assert d.observe((0.1, 0.1, 1.0), 0.6) == TIMEOUT and not d.backing
    lim = MoveLimits(**{**limits(stop_distance=0.35, robot_radius=0.15).__dict__, "back_up": True})
    o = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim, target=(0.0, 0.5))
    wall = Scan(-0.1, 0.1, 0.05, 10.0, [0.3] * 3)
    assert o.observe((0.0, 0.1, math.pi / 2), 0.3, None, wall) == OBSTACLE and not o.backing
    lim = MoveLimits(**{**limits(step_timeout=2.0).__dict__, "back_up": True})
    b = DiffMove(0, (0.0, 1.0), (0.0, 0.0, math.pi / 2), 0.0, lim, target=(0.0, 0.5))
    assert b.observe((0.0, 0.3, math.pi / 2), 1.0) is None and not b.backing
    assert b.observe((0.0, 0.3, math.pi / 2), 2.0) is None and b.backing
    assert b.result == TIMEOUT and b.timed_out(4.0) == TIMEOUT
    assert b.observe((0.08, 0.06, math.pi / 2), 3.0) is None  # 0.06 m up its line
    assert b.observe((0.08, 0.04, math.pi / 2), 3.1) == TIMEOUT  # home along it, 0.09 m away


@pytest.mark.parametrize("drive", ["holonomic", "differential"])
def test_a_back_up_that_takes_the_robot_farther_from_its_start_ends(drive):
    """Backing up from 0.3 m up the line, the robot goes the other way (a pursuit gone astray,
    a base pushed): the back-up ends with the move's outcome once it is more than what reach
    leaves of a step (0.05 m) farther from the start than when it began, not after another
    step_timeout of driving blind."""
    lim = MoveLimits(**{**limits(step_timeout=2.0).__dict__, "back_up": True})
    cls = DiffMove if drive == "differential" else Move
    b = cls(0, (0.0, 1.0), (0.0, 0.0, math.pi / 2), 0.0, lim, target=(0.0, 0.5))
    b.observe((0.0, 0.3, math.pi / 2), 1.0)
    assert b.observe((0.0, 0.3, math.pi / 2), 2.0) is None and b.backing
    assert b.observe((0.0, 0.34, math.pi / 2), 2.1) is None  # 0.04 m farther: still backing
    assert b.observe((0.04, 0.34, math.pi / 2), 2.2) is None  # 0.0566 from where it began
    assert b.observe((0.0, 0.36, math.pi / 2), 2.3) == TIMEOUT  # 0.06 m farther


def test_a_wedged_turn_is_blocked_exactly_when_its_window_has_passed():
    """stall_time 0.5 s (25 periods): the turn's window holds every sample from the start, all
    at no turn: turn_blocked at 0.5 s, not a period later."""
    lim = limits(stall_time=0.5)
    m = DiffMove(0, (0.0, 1.0), (0.0, 0.0, 0.0), 0.0, lim)
    outs = [m.observe((0.0, 0.0, 0.0), k * 0.02) for k in range(1, 27)]
    assert outs.index(TURN_BLOCKED) == 24  # the 25th pose, at 0.5 s


# -- a laser that stops the robot only for what is in its way; bumps seen in about a second --


def wall_ahead(robot: Unicycle, wall_x: float, n: int = 360) -> Scan:
    """A laser's scan of a wall across x = ``wall_x`` (east of the robot) from where the
    unicycle is: beams from angle -pi in its frame, 3.5 m range, no return beyond."""
    a = -math.pi + np.arange(n) * (2 * math.pi / n)
    c = np.cos(robot.yaw + a)
    with np.errstate(divide="ignore"):
        r = np.where(c > 1e-9, (wall_x - robot.x) / c, np.inf)
    return Scan(-math.pi, 2 * math.pi / n, 0.12, 3.5, np.where(r <= 3.5, r, np.inf))


@pytest.mark.parametrize("stop", [0.175, 0.25, 0.3, 0.4])
def test_a_wall_beyond_the_moves_end_never_ends_it_whatever_stop_distance(stop):
    """A cell beside a wall: its lattice point (0.5 m east) lies 0.25 m from the wall, and the
    robot is 0.125 m in radius. With every stop_distance from the radius + 0.05 m to 0.4 m the
    move into it reaches its end, a 360-beam scan showing the wall all the way (before this
    rule a stop_distance over 0.25 m stopped it short: an obstacle, the cell cut off). The same
    wall 0.1 m past the end (within the radius) stops the move before it starts."""
    lim = limits(stop_distance=stop, robot_radius=0.125, approach_velocity_scaling_dist=0.2)
    for wall_x, want in ((0.75, REACHED), (0.6, OBSTACLE)):
        robot = Unicycle(0.0, 0.0, 0.0)
        m = Motion(lim, COMPASS)
        v = m.start(1, robot.pose(), 1.0, wall_ahead(robot, wall_x))
        if want == OBSTACLE:
            assert v == OBSTACLE
            continue
        t = 1.0
        for _ in range(500):
            robot.step(v, T)
            t += T
            out = m.move.observe(robot.pose(), t, None, wall_ahead(robot, wall_x))
            if out is not None:
                break
            v = m.command(t)
        assert out == REACHED and robot.x >= 0.9 * STEP, (stop, robot.x)


def test_a_scan_is_seen_from_where_the_scanner_has_moved_to():
    """A return 1 m ahead, seen after driving 0.4 m forward: 0.6 m ahead; after turning left
    by 90 degrees as well: 0.6 m to the right (the scanner's -y)."""
    sc = Scan(-0.01, 0.01, 0.05, 10.0, [1.0, 1.0, 1.0])  # three beams around straight ahead
    ahead = sc.moved(0.4, 0.0, 0.0)
    assert ahead.ahead(0.0, 0.05) == pytest.approx(0.6, abs=1e-3)
    right = sc.moved(0.4, 0.0, math.pi / 2)
    assert right.ahead(-math.pi / 2, 0.05) == pytest.approx(0.6, abs=1e-3)
    assert right.ahead(0.0, 0.05) == math.inf
    assert len(right) == len(sc) == 3


class LateUnicycle(Unicycle):
    """A unicycle whose commands act only ``delay`` s after they were sent (command latency)."""

    def __init__(self, delay: float, **kw) -> None:
        super().__init__(**kw)
        self.queue: list = []
        self.delay, self.t = delay, 0.0

    def step(self, cmd, dt, n=20):
        self.t += dt
        self.queue.append((self.t + self.delay, cmd))
        now = STOP
        while self.queue and self.queue[0][0] <= self.t + 1e-9:
            now = self.queue.pop(0)[1]
        self.now = getattr(self, "now", STOP) if now is STOP and self.queue else now
        super().step(self.now, dt, n)


def test_a_base_that_hits_a_wall_at_speed_is_blocked_in_about_halt_time_not_stall_time():
    """Driving east at 0.5 m/s into a wall 0.3 m off: with halt_time 0.5 s the move is blocked
    within 0.5 s and three periods of the contact; with halt_time 0 only stall_time (3 s)
    after the drive began. A base that never got going (pressed against the wall from the
    start) is blocked after three halt_times (1.5 s), and one whose commands act 0.8 s late,
    in free space, is never read as halted: it gets going within that allowance."""
    for halt, within in ((0.5, 0.5 + 3 * T), (0.0, None)):
        robot = Unicycle(0.0, 0.0, 0.0, wall_x=0.3)
        m = Motion(limits(stall_time=3.0, halt_time=halt), COMPASS)
        v, t, hit = m.start(1, robot.pose(), 1.0), 1.0, None
        for _ in range(400):
            robot.step(v, T)
            t += T
            if hit is None and robot.x >= 0.3 - 1e-3:  # within a substep of it
                hit = t
            out = m.move.observe(robot.pose(), t)
            if out is not None:
                break
            v = m.command(t)
        assert out == BLOCKED and hit is not None
        if within is not None:
            assert t - hit <= within, (t - hit, halt)
        else:
            assert t - 1.0 >= 3.0 - 1e-9
    pressed = Unicycle(0.0, 0.0, 0.0, wall_x=0.0)
    out, t, _ = drive(Motion(limits(stall_time=2.0, halt_time=0.5), COMPASS), pressed, 1)
    assert out == BLOCKED and t - 1.0 == pytest.approx(1.5, abs=T)
    late = LateUnicycle(0.8, x=0.0, y=0.0, yaw=0.0)
    out, t, _ = drive(Motion(limits(stall_time=3.0, halt_time=0.5), COMPASS), late, 1)
    assert out == REACHED and late.x >= 0.45


# -- the angle seam, and the turning time of a move that ends mid-turn (issue 45) ------------


class SeamUnicycle(Unicycle):
    """A unicycle that also keeps how far it has turned in all, unwrapped."""

    def step(self, cmd, dt, n=20):
        before = self.yaw
        super().step(cmd, dt, n)
        self.turned = getattr(self, "turned", 0.0) + wrap(self.yaw - before)


def test_a_turn_whose_shorter_way_crosses_the_seam_goes_that_way():
    """Facing -pi/2 (south), told west (pi): the shorter way is clockwise by a quarter turn,
    across +-pi; counter-clockwise is three quarters. The base turns negative by about pi/2,
    in the time of a quarter turn (at most 1.8 rad/s, slowing to stop: under 1.6 s)."""
    m, robot = Motion(limits(), COMPASS), SeamUnicycle(1.0, 1.0, -math.pi / 2)
    out, t, cmds = drive(m, robot, 3)
    assert out == REACHED
    turn = [c[2] for c in cmds if c[0] == 0.0]
    assert turn and all(w < 0 for w in turn)
    assert robot.turned == pytest.approx(-math.pi / 2, abs=0.1)
    assert m.move.t_drive - m.move.t0 < 1.6
    assert robot.x == pytest.approx(1.0 - 0.9 * STEP, abs=0.03)


def test_allow_reversing_judges_the_wrapped_angle_not_the_raw_one():
    """Facing -2.5 rad, told west (pi): the raw difference (5.64 rad) is more than a quarter
    turn, the wrapped one (pi - 2.5 = 0.64 rad, clockwise) is not: with allow_reversing the base
    turns 0.64 rad clockwise and drives forward, not backwards."""
    m = Motion(limits(allow_reversing=True), COMPASS)
    robot = SeamUnicycle(1.0, 1.0, -2.5)
    out, t, cmds = drive(m, robot, 3)
    assert out == REACHED and m.move.sign == 1.0
    assert all(c[0] >= 0.0 for c in cmds) and any(c[0] > 0.0 for c in cmds)
    assert robot.turned == pytest.approx(-(math.pi - 2.5), abs=0.1)


def test_a_wedged_turn_whose_yaw_jitters_across_the_seam_is_blocked_on_time():
    """Wedged facing west: its yaw reads pi - 0.005 and -pi + 0.005 by turns (noise across the
    seam), told north. Unwrapped, it turned nothing: turn_blocked when the window (0.5 s,
    25 poses) has passed, as a base wedged away from the seam."""
    lim = limits(stall_time=0.5)
    m = DiffMove(0, (0.0, 1.0), (0.0, 0.0, math.pi - 0.005), 0.0, lim)
    yaws = [math.pi - 0.005 if k % 2 else -math.pi + 0.005 for k in range(1, 27)]
    outs = [m.observe((0.0, 0.0, y), k * 0.02) for k, y in enumerate(yaws, 1)]
    assert outs.index(TURN_BLOCKED) == 24


def test_a_move_that_ends_mid_turn_reports_its_turning_time(tmp_path):
    """A turn wedged until turn_blocked, and one that times out mid-turn: each decision's
    turn_time is the whole move (it never drove), the motion status's turning_s their sum,
    and a bag's summary says the share of move time spent turning."""
    from tdavq_ros.bags.analysis import _decisions

    seen = []
    m = Motion(limits(stall_time=0.5), COMPASS, seen.append)
    wedged = Unicycle(0.0, 0.0, 0.0, turns=False)
    out, t, _ = drive(m, wedged, 0)
    assert out == TURN_BLOCKED
    m.ended(out, t, 1)
    slow = Motion(limits(step_timeout=0.4, stall_time=5.0), COMPASS, seen.append)
    crawl = Unicycle(0.0, 0.0, 0.0, tau=50.0)  # turns, far too slowly for the timeout
    out2, t2, _ = drive(slow, crawl, 2)
    assert out2 == TIMEOUT
    slow.ended(out2, t2, 1)
    assert [d.turn_time for d in seen] == pytest.approx([t - 1.0, t2 - 1.0])
    assert float(m.status().values["turning_s"]) == pytest.approx(t - 1.0, abs=0.05)
    rows = [[d.t_start, d.t_end, d.action, 3 if d.outcome == TURN_BLOCKED else 2, d.progress,
             d.trial, d.turn_time] for d in seen]  # fmt: skip
    assert "turning in place 100 % of the move time" in _decisions(rows, tmp_path)


def test_a_base_creeping_against_a_wall_is_blocked_not_timed_out():
    """Pressed into a wall at a slant, a base slides along it, and its odometry counts a little
    of the slide as progress: 0.02 m/s along the move, commanded 0.5. The stall window (3 s)
    sees 0.06 m, more than min_progress of a step (0.05 m), and waits for the timeout (10 s);
    the halt rule calls it blocked once the drive has gone three halt_times (1.5 s) without
    getting going."""

    class Creeper(Unicycle):
        def step(self, cmd, dt, n=20):
            self.x += 0.02 * dt if cmd[0] > 0 else 0.0

    for halt, want in ((0.5, BLOCKED), (0.0, TIMEOUT)):
        m = Motion(limits(stall_time=3.0, halt_time=halt), COMPASS)
        out, t, _ = drive(m, Creeper(0.0, 0.0, 0.0), 1)
        assert out == want, halt
        if want == BLOCKED:
            assert t - 1.0 == pytest.approx(1.5, abs=T)


def test_near_and_snap_judge_each_axis_against_its_own_coordinate():
    """Points of Lattice(0, 0, 0.5) at (0.25 + 0.5 i, 0.25 + 0.5 j). ``near``: within
    ANCHOR_TOL (0.25) steps, 0.125 m, on each axis, the edge included (0.875 - 0.75 = 0.125
    exactly in binary); ``snap`` moves each axis to its point and hands back the pose itself only
    when both already lie on it."""
    from tdavq_ros.training.motion.lattice import snap

    lat = Lattice(0.0, 0.0, 0.5)
    assert lat.near((1.25, 0.75)) and lat.near((1.25 + 0.125, 0.75)) and lat.near((1.25, 0.875))
    assert not lat.near((1.25 + 0.13, 0.75)) and not lat.near((1.25, 0.75 + 0.13))
    assert not lat.near((1.25, 1.05))  # 0.2 m from (1.25, 1.25): over 0.125
    for pose, want in (((1.30, 0.75), (1.25, 0.75)), ((1.25, 0.80), (1.25, 0.75)),
                       ((1.30, 0.80), (1.25, 0.75))):  # fmt: skip
        p = np.array([*pose, 0.3, 1.0])
        out = snap(p, lat)
        assert out is not p and tuple(out[:2]) == want and out[2] == 0.3, (pose, out)
        assert tuple(p[:2]) == pose  # a copy: the pose itself is not changed
    on = np.array([1.25, 0.75, 0.3, 1.0])
    assert snap(on, lat) is on
