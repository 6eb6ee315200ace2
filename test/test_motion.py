"""Moves (motion primitives) against trajectories computed here: an ideal base, walls, first-order
lag, latency, pose noise, slow creep, contact forces, the command ramp (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tdavq_ros.training.motion import (
    BLOCKED,
    REACHED,
    TIMEOUT,
    Fit,
    Move,
    MoveLimits,
    ramped,
)
from tdavq_ros.training.settings import PlannerSettings

STEP, T = 0.5, 0.01  # a task step of 0.5 m, a 100 Hz control period
V = STEP / T  # the default speed: one step per period


def limits(**kw) -> MoveLimits:
    return MoveLimits.of(PlannerSettings(**kw), STEP, T)


def run(move: Move, poses, dt: float = T, wrenches=None):
    """Feed poses at dt, 2 dt, ...: (outcome, sample index) when the move ends, else (None, n)."""
    for i, p in enumerate(poses, start=1):
        w = None if wrenches is None else wrenches[i - 1]
        out = move.observe(p, move.t0 + i * dt, w)
        if out is not None:
            return out, i
    return None, len(poses)


def test_limits_resolve_the_automatic_values_from_the_speed():
    lim = limits()
    assert lim.speed == pytest.approx(V) and lim.step == STEP
    assert lim.stall_time == pytest.approx(3 * T) and lim.step_timeout == pytest.approx(10 * T)
    half = limits(max_speed=V / 2)  # clamped: a move takes two periods
    assert half.speed == pytest.approx(V / 2) and half.stall_time == pytest.approx(6 * T)
    own = limits(speed=0.25, stall_time=0.7, step_timeout=9.0)
    assert own.speed == 0.25 and own.stall_time == 0.7 and own.step_timeout == 9.0


def test_the_ideal_base_completes_a_move_in_one_period_and_a_wall_blocks_it_after_stall_time():
    m = Move(1, (1.0, 0.0), (0.25, 0.25), 1.0, limits())
    assert run(m, [(0.75, 0.25)]) == (REACHED, 1) and m.progress == pytest.approx(1.0)
    m = Move(0, (0.0, 1.0), (0.25, 0.25), 1.0, limits())
    assert run(m, [(0.25, 0.25)] * 10) == (BLOCKED, 3)  # stall_time = 3 periods
    m = Move(0, (0.0, 1.0), (0.25, 0.25), 1.0, limits(stall_time=5 * T))
    assert run(m, [(0.25, 0.25)] * 10) == (BLOCKED, 5)


def first_order(tau: float, v0: float, v1: float, latency: float, t: float) -> float:
    """Distance along the direction of a base whose velocity goes from v0 (before the command)
    to v1 with time constant tau, the command applied after ``latency`` (closed form)."""
    if t <= latency:
        return v0 * t
    u = t - latency
    return v0 * latency + v1 * u + (v0 - v1) * tau * (1.0 - math.exp(-u / tau))


@pytest.mark.parametrize("tau_periods", [0.3, 1.0])
@pytest.mark.parametrize("latency_periods", [0.0, 1.0])
@pytest.mark.parametrize("start", ["rest", "reversal"])
def test_a_lagging_late_base_reaches_and_is_never_read_as_blocked(
    tau_periods, latency_periods, start
):
    tau, lat = tau_periods * T, latency_periods * T
    v0 = 0.0 if start == "rest" else -V  # a reversal: the last move went the other way at V
    poses = [(first_order(tau, v0, V, lat, k * T), 0.0) for k in range(1, 40)]
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, limits())
    out, n = run(m, poses)
    assert out == REACHED, (out, n, [round(p[0] / STEP, 2) for p in poses[:n]])
    # it ends at the first pose past reach (0.9 of a step), not before
    first = next(k for k, p in enumerate(poses, start=1) if p[0] / STEP >= 0.9)
    assert n == first


def test_pose_noise_of_5_percent_of_a_step_makes_no_bump_in_free_space_and_walls_still_block():
    rng = np.random.default_rng(0)
    sigma = 0.05 * STEP
    free, wall = [], []
    for _ in range(500):  # free space: the half-speed base of max_speed = V/2, with lag
        lim = limits(max_speed=V / 2)
        m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
        poses = [(first_order(0.5 * T, 0.0, V / 2, 0.0, k * T) + rng.normal(0, sigma),
                  rng.normal(0, sigma)) for k in range(1, 60)]  # fmt: skip
        free.append(run(m, poses)[0])
        m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)  # against a wall: it never moves
        poses = [(rng.normal(0, sigma), rng.normal(0, sigma)) for _ in range(60)]
        wall.append(run(m, poses))
    assert free.count(REACHED) == 500
    outcomes = [o for o, _ in wall]
    assert outcomes.count(REACHED) == 0 and outcomes.count(BLOCKED) >= 490, outcomes
    # and it takes little more than the window: the stall time is 6 periods here
    assert np.median([n for o, n in wall if o == BLOCKED]) <= 8


def test_a_crawling_base_times_out():
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, limits(min_progress=0.01))
    creep = [(0.004 * STEP * k, 0.0) for k in range(1, 20)]  # 0.4 % of a step a period
    assert run(m, creep) == (TIMEOUT, 10)
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, limits())
    assert m.timed_out(m.t0 + 9 * T) is None and m.timed_out(m.t0 + 10 * T) == TIMEOUT


def test_a_contact_force_against_the_motion_blocks_at_once_and_others_do_not():
    lim = limits(contact_force=5.0)
    down = (0.0, -1.0)
    m = Move(2, down, (0.16, 0.01), 0.0, lim)
    surface = (0.0, 20.0, 0.0)  # the surface pushes the peg up: against a downward move
    assert run(m, [(0.16, 0.01)], wrenches=[surface]) == (BLOCKED, 1)
    m = Move(0, (0.0, 1.0), (0.16, 0.01), 0.0, lim)  # the same push along an upward move
    assert run(m, [(0.16, 0.01)], wrenches=[surface]) == (None, 1)
    m = Move(2, down, (0.16, 0.01), 0.0, lim)
    assert run(m, [(0.16, 0.01)], wrenches=[(0.0, 4.0, 0.0)]) == (None, 1)  # below 5 N
    m = Move(2, down, (0.16, 0.01), 0.0, limits())  # contact_force 0: off
    assert run(m, [(0.16, 0.01)], wrenches=[surface]) == (None, 1)


def test_the_window_speed_is_the_least_squares_fit():
    """The running sums give numpy's fit over exactly the window's poses."""
    rng = np.random.default_rng(3)
    lim = limits(stall_time=8 * T, step_timeout=1.0, min_progress=1e-6)
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
    ts, xs, ys = [0.0], [0.0], [0.0]
    for k in range(1, 30):
        x, y = 0.001 * k + rng.normal(0, 1e-3), -0.002 * k + rng.normal(0, 1e-3)
        assert m.observe((x, y), k * T) is None
        ts.append(k * T)
        xs.append(x)
        ys.append(y)
    keep = [i for i, t in enumerate(ts) if t >= ts[-1] - 8 * T - 1e-12]
    vx = np.polyfit(np.array(ts)[keep], np.array(xs)[keep], 1)[0]
    vy = np.polyfit(np.array(ts)[keep], np.array(ys)[keep], 1)[0]
    assert m.speed() == pytest.approx(math.hypot(vx, vy), rel=1e-6)


def test_the_ramp_limits_the_change_of_the_command():
    assert ramped((1.0, 0.0), (0.0, 0.0), 0.1, 0.0) == (1.0, 0.0)  # off
    assert ramped((1.0, 0.0), (0.0, 0.0), 0.1, 2.0) == pytest.approx((0.2, 0.0))
    assert ramped((1.0, 0.0), (0.9, 0.0), 0.1, 2.0) == (1.0, 0.0)  # close enough: there
    vx, vy = ramped((0.0, 1.0), (1.0, 0.0), 0.1, 2.0)  # a turn: along the difference
    assert math.hypot(vx - 1.0, vy) == pytest.approx(0.2)
    assert (vx - 1.0) == pytest.approx(-vy)


def test_the_motion_status_counts_outcomes_rate_and_bumps_over_the_last_moves():
    """/diagnostics' motion entry, recomputed here: decisions per second over the last 100
    ends, bumps (every outcome but reached) per 100 of the last 100, WARN once more than a
    quarter of them timed out, and the limits in use."""
    from tdavq_ros.training.motion import BLOCKED, REACHED, TIMEOUT, Motion
    from tdavq_ros.training.online_status import OK, WARN

    lim = limits(stall_time=0.2, step_timeout=2.0)
    got = []
    m = Motion(lim, [(1.0, 0.0)], got.append)
    s = m.status()
    assert (s.level, s.message) == (OK, "0.0 decisions/s, 0 bumps per 100")
    assert m.rate() == 0.0
    outcomes = [REACHED] * 80 + [BLOCKED] * 20 + [TIMEOUT] * 25 + [REACHED] * 5
    for k, o in enumerate(outcomes):  # 130 moves, one every 0.04 s
        m.start(0, np.zeros(2), 0.04 * k)
        m.ended(o, 0.04 * k + 0.03, trial=1)
    last = outcomes[-100:]
    ends = [0.04 * k + 0.03 for k in range(len(outcomes))][-100:]
    rate = 99 / (ends[-1] - ends[0])
    bumps = 100.0 * sum(o != REACHED for o in last) / 100
    assert m.rate() == pytest.approx(rate)
    s = m.status()
    assert s.name == "motion" and s.level == OK  # 25 timeouts of 100: not more than a quarter
    assert s.message == f"{rate:.1f} decisions/s, {bumps:.0f} bumps per 100"
    assert s.values == {
        "decisions_per_s": f"{rate:.2f}",
        "reached": 85,
        "blocked": 20,
        "timed_out": 25,
        "turn_blocked": 0,
        "obstacle": 0,
        "bumps_per_100": f"{bumps:.1f}",
        "turning_s": "0.0",
        "drive": "holonomic",
        "speed": f"{lim.speed:.3g}",
        "stall_time": "0.2",
        "step_timeout": "2",
    }
    m.start(0, np.zeros(2), 9.0)
    m.ended(TIMEOUT, 9.1, trial=2)  # 26 of the last 100
    assert m.status().level == WARN
    assert got[-1].trial == 2 and got[-1].outcome == TIMEOUT and got[-1].t_end == 9.1
    same = Motion(lim, [(1.0, 0.0)])
    for _ in range(3):  # ends at one instant: no rate rather than a division by zero
        same.start(0, np.zeros(2), 1.0)
        same.ended(REACHED, 1.0, trial=1)
    assert same.rate() == 0.0


# -- a move's speed and progress against numpy (the edges the training mutation run named) -----


def test_a_moves_speed_is_the_least_squares_slope_of_its_window_and_progress_its_projection():
    from tdavq_ros.training.motion import Move, MoveLimits, ramped

    lim = MoveLimits(step=0.5, speed=0.5, accel=0.0, reach=5.0, min_progress=0.0,
                     stall_time=0.35, step_timeout=100.0, contact_force=0.0)  # fmt: skip
    m = Move(1, (0.6, 0.8), (1.0, 2.0), 10.0, lim)
    assert m.speed() is None  # one pose: no speed
    rng = np.random.default_rng(0)
    ts, xs, ys = [0.0], [0.0], [0.0]
    for k in range(1, 9):
        t = 0.1 * k
        x, y = 0.3 * 0.6 * t + rng.normal(0, 1e-3), 0.3 * 0.8 * t + rng.normal(0, 1e-3)
        assert m.observe((1.0 + x, 2.0 + y), 10.0 + t) is None
        ts.append(t), xs.append(x), ys.append(y)
        assert m.progress == pytest.approx((0.6 * x + 0.8 * y) / 0.5)
        # the window: the poses of the last stall_time
        keep = [i for i, s in enumerate(ts) if s >= t - 0.35 - 1e-9]
        if len(keep) >= 2:
            vx = np.polyfit(np.array(ts)[keep], np.array(xs)[keep], 1)[0]
            vy = np.polyfit(np.array(ts)[keep], np.array(ys)[keep], 1)[0]
            assert m.speed() == pytest.approx(math.hypot(vx, vy), rel=1e-6)
    assert m.target() == (0.6 * 0.5, 0.8 * 0.5, 0.0)
    # the ramp: towards the target by at most accel * dt along the gap, at once without accel
    assert ramped((3.0, 4.0), (0.0, 0.0), 0.1, 10.0) == pytest.approx((0.6, 0.8))
    assert ramped((3.0, 4.0), (0.0, 0.0), 0.1, 0.0) == (3.0, 4.0)
    assert ramped((0.3, 0.4), (0.0, 0.0), 0.1, 10.0) == (0.3, 0.4)  # within reach: exactly
    assert ramped((3.0, 4.0), (1.0, 1.0), -1.0, 10.0) == (1.0, 1.0)  # no time: no change


@pytest.mark.parametrize(
    "ends", [[], [1.0], [1.0, 1.5], [0.0, 0.0, 2.0], [0.0, 2.0, 2.0], [3.0, 1.0, 2.0]]
)
def test_the_decision_rate_is_the_count_over_the_span_of_the_last_ends(ends):
    """(n - 1) / (last - first) over the ends kept, 0 with fewer than two or no time between
    the first and the last (whatever lies between them)."""
    from tdavq_ros.training.motion import Motion

    m = Motion(limits(), [(1.0, 0.0)])
    for t in ends:
        m.start(0, np.zeros(2), t)
        m.ended(REACHED, t, trial=1)
    span = ends[-1] - ends[0] if len(ends) >= 2 else 0.0
    want = (len(ends) - 1) / span if span > 0 else 0.0
    assert m.rate() == pytest.approx(want)


def test_stop_drops_the_move_and_a_held_outcome_and_the_next_move_ramps_from_rest():
    """``stop``: no move, nothing held, the last command zero (a next move's first command is
    ramped from rest, at most accel * dt); ``hold``: stand still, keep the outcome, keep the
    move (its outcome is taken on the next pose)."""
    from tdavq_ros.training.motion import STOP, Motion

    lim = limits(accel=1000.0)  # 10 m/s per period: full speed (50 m/s) after 5 periods
    m = Motion(lim, [(1.0, 0.0)])
    m.start(0, np.zeros(2), 0.0)
    for k in range(1, 10):  # ramp up to full speed
        v = m.command(k * T)
    assert v == pytest.approx((lim.speed, 0.0, 0.0))
    assert m.hold(BLOCKED) == STOP and m.held == BLOCKED and m.move is not None
    assert m.v == STOP
    m.start(0, np.zeros(2), 2.0)
    m.hold(TIMEOUT)
    assert m.stop() == STOP
    assert m.move is None and m.held is None and m.v == STOP
    v = m.start(0, np.zeros(2), 2.0 + T)  # T after the stop: accel * T from rest
    assert math.hypot(*v) == pytest.approx(1000.0 * T)


# -- a move's edges, each at its exact value (the training mutation run's survivors) ------------


def test_a_move_is_reached_at_exactly_reach_of_a_step():
    lim = limits()  # reach 0.9
    east = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
    assert east.observe((0.9 * STEP - 1e-6, 0.0), T) is None
    east = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
    assert east.observe((0.9 * STEP, 0.0), T) == REACHED  # 0.45 / 0.5 is 0.9 exactly


def test_a_contact_force_blocks_only_past_its_limit_and_only_against_the_move():
    """East (dy = 0) at ``contact_force`` 0.5 N: Fx = -0.5 N (at the limit) goes on, -0.5 N
    less a hair blocks; Fy of any size is across the move; +Fx is with it."""
    lim = limits(contact_force=0.5)
    cases = [((-0.5, 0.0), None), ((-0.5 - 1e-9, 0.0), BLOCKED), ((-0.75, 0.0), BLOCKED),
             ((0.0, -9.0), None), ((0.0, 9.0), None), ((9.0, 0.0), None)]  # fmt: skip
    for (fx, fy), want in cases:
        m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
        assert m.observe((0.01, 0.0), T, (fx, fy, 0.0)) == want, (fx, fy)


def test_stall_and_timeout_are_judged_from_exactly_their_time_on():
    """At ``rel`` = stall_time (1 - eps) a robot that has not moved is blocked, a hair before
    not yet; at step_timeout (1 - eps) a crawling move times out, a hair before not yet."""
    eps = 1e-9
    lim = limits(stall_time=0.25, step_timeout=2.0)
    at = 0.25 * (1.0 - eps)
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
    assert m.observe((0.0, 0.0), at - 1e-6) is None
    assert m.observe((0.0, 0.0), at) == BLOCKED
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
    assert m.timed_out(2.0 * (1.0 - eps) - 1e-6) is None
    assert m.timed_out(2.0 * (1.0 - eps)) == TIMEOUT


def test_a_move_is_blocked_below_min_progress_over_stall_time_not_at_it():
    """The fitted speed times stall_time against min_progress * step: 0.25 s, 0.1 * 0.5 m;
    poses at a constant speed of exactly 0.2 m/s (0.05 m over 0.25 s) are not blocked, slower
    ones are. Times and positions are binary fractions, so the fit is exact."""
    lim = limits(stall_time=0.25, step_timeout=100.0, min_progress=0.1)
    for speed, want in ((0.2, None), (0.1875, BLOCKED)):
        m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, lim)
        out = None
        for k in range(1, 9):  # every 1/32 s up to 0.25 s
            t = k / 32
            out = m.observe((speed * t, 0.0), t)
        assert out == want, speed
        assert m.speed() == pytest.approx(speed, abs=1e-12)


def test_poses_at_one_instant_give_no_speed():
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, limits(stall_time=1.0, step_timeout=100.0))
    m2 = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, limits(stall_time=1.0, step_timeout=100.0))
    assert m.speed() is None  # one pose (the start)
    assert _window([0.0, 0.0, 0.0]).speed() is None  # three poses all at t = 0: den = 0
    m2.observe((0.001, 0.0), 0.001)  # two poses 1 ms apart: a speed of 1 m/s
    assert m2.speed() == pytest.approx(1.0)


def test_the_ramp_at_small_accelerations_and_on_both_axes():
    assert ramped((1.0, 0.0), (0.0, 0.0), 0.1, 0.5) == pytest.approx((0.05, 0.0))
    assert ramped((0.0, -1.0), (0.0, 1.0), 0.25, 2.0) == pytest.approx((0.0, 0.5))
    assert ramped((0.0, 0.5), (0.0, 0.0), 0.25, 2.0) == (0.0, 0.5)  # gap = room: there


def test_a_new_motion_commands_from_rest_with_its_clock_at_zero():
    """The first command ramps from zero velocity over the time since t = 0."""
    from tdavq_ros.training.motion import Motion

    m = Motion(limits(accel=10.0), [(1.0, 0.0)])
    v = m.start(0, np.zeros(2), 1.0)  # 1 s since t = 0: 10 m/s of the 50
    assert v == pytest.approx((10.0, 0.0, 0.0))


def test_a_decision_reports_its_move_start_end_action_outcome_progress_and_trial():
    from tdavq_ros.training.motion import Decision, Motion

    got = []
    m = Motion(limits(), [(0.0, 1.0), (1.0, 0.0)], got.append)
    m.start(1, np.array([1.0, 2.0]), 3.0)
    m.move.observe((1.25, 2.0), 3.01)  # half a step east
    m.ended(BLOCKED, 3.02, trial=7)
    assert got == [Decision(3.0, 3.02, 1, BLOCKED, 0.5, 7)]
    m.start(0, np.array([1.0, 2.0]), 4.0)
    m.ended(TIMEOUT, 6.0, trial=7)  # ended without a pose: no progress
    assert got[-1] == Decision(4.0, 6.0, 0, TIMEOUT, 0.0, 7)


def test_the_rate_is_over_the_last_100_ends_only():
    from tdavq_ros.training.motion import Motion

    m = Motion(limits(), [(1.0, 0.0)])
    ends = [0.001 * k * k for k in range(150)]  # gaps that grow: the window matters
    for t in ends:
        m.start(0, np.zeros(2), t)
        m.ended(REACHED, t, trial=1)
    last = ends[-100:]
    assert m.rate() == pytest.approx(99 / (last[-1] - last[0]))


def _window(times):
    """A move whose stall window holds exactly these (time, x = time) samples."""
    m = Move(1, (1.0, 0.0), (0.0, 0.0), 0.0, limits(stall_time=100.0, step_timeout=1e3))
    m._fit = Fit(2)
    for t in times:
        m._fit.add(t, t, 0.0)
    return m


@pytest.mark.parametrize(
    "times, has_speed",
    [
        ((0.0, 5.5e-5), True),  # den = h^2 = 3.0e-9 > 1e-9 * 1 * 2
        ((0.0, 3.5e-5), False),  # 1.2e-9 <= 2e-9: too close to tell a slope
        ((10.0, 10.001), True),  # den 1e-6 > 1e-9 * stt (200) * 2 = 4e-7
        ((10.0, 10.0001), False),  # 1e-8 <= 4e-7: the guard scales with the times' size
    ],
)
def test_a_window_too_narrow_for_a_slope_gives_no_speed(times, has_speed):
    """The least-squares denominator n stt - st^2 against 1e-9 max(stt, 1) n: below it the
    fit is cancellation noise (the guard is relative to the times' magnitude)."""
    m = _window(times)
    n = len(times)
    stt, st = sum(t * t for t in times), sum(times)
    assert (n * stt - st * st > 1e-9 * max(stt, 1.0) * n) == has_speed  # the case is as named
    v = m.speed()
    assert (v is not None) == has_speed
    if has_speed:
        assert v == pytest.approx(1.0, rel=1e-3)
