"""The map pose from a localiser that speaks only on motion, and poses at another input's stamp
(``training/motion/poses.py``, ``training/localization.py``; no ROS). Expected poses come from
3 x 3 homogeneous matrices built here, not from the code's compose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tdavq_ros.training.localization import Localization
from tdavq_ros.training.motion import Localizer, PoseHistory
from tdavq_ros.training.trainer import Phase


def mat(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def pose_of(m: np.ndarray) -> tuple[float, float, float]:
    return m[0, 2], m[1, 2], math.atan2(m[1, 0], m[0, 0])


def close(a, b, tol=1e-9) -> bool:
    return (abs(a[0] - b[0]) < tol and abs(a[1] - b[1]) < tol
            and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < tol)  # fmt: skip


def test_a_pose_between_two_stamps_is_interpolated_the_short_way_round():
    """Halfway between yaw 3.0 and -3.0 (0.28 rad apart across the seam) is pi, not 0; before
    the history is the first pose, after it the last."""
    h = PoseHistory()
    h.add(1.0, (0.0, 0.0, 3.0))
    h.add(2.0, (1.0, 2.0, -3.0))
    h.add(3.0, (3.0, 2.0, -3.0))
    x, y, yaw = h.at(1.5)
    assert (x, y) == pytest.approx((0.5, 1.0)) and abs(abs(yaw) - math.pi) < 1e-12
    assert h.at(2.25) == pytest.approx((1.5, 2.0, -3.0))
    assert h.at(0.0) == (0.0, 0.0, 3.0) and h.at(9.0) == (3.0, 2.0, -3.0)
    assert PoseHistory().at(1.0) is None and PoseHistory().since(1.0) is None


def test_the_history_keeps_its_span_and_the_motion_since_is_in_the_old_frame():
    h = PoseHistory(span=1.0)
    for k in range(40):
        h.add(0.1 * k, (0.1 * k, 0.0, 0.0))
    assert h.poses[0][0] >= 3.9 - 1.0 - 0.1 - 1e-9 and len(h.poses) <= 12
    g = PoseHistory()
    g.add(0.0, (1.0, 1.0, math.pi / 2))  # facing north
    g.add(1.0, (1.0, 2.0, math.pi))  # one metre north, then facing west
    # in the frame it had at 0 s: one metre forward, turned left by 90 degrees
    assert close(g.since(0.0), (1.0, 0.0, math.pi / 2))


def test_the_map_pose_is_the_last_fix_composed_with_the_odometry_since_its_stamp():
    """map pose = fix * odom(fix stamp)^-1 * odom(now), as TF's map -> odom gives it, with the
    odometry at the fix's stamp interpolated between its samples."""
    loc = Localizer()
    odom = [(0.1 * k, (0.2 * k, 0.05 * k * k, 0.3 * k)) for k in range(11)]
    assert loc.odometry(*odom[0]) is None  # no fix yet: no pose
    for t, p in odom[1:6]:
        loc.odometry(t, p)
    fix_t, fix = 0.35, (4.0, -2.0, 2.5)  # stamped between the 4th and 5th odometry samples
    assert loc.fix(fix_t, fix) == 0.0  # the first fix moves nothing that was there
    for t, p in odom[6:]:
        got = loc.odometry(t, p)
        a, b = np.array(odom[3][1]), np.array(odom[4][1])
        at = tuple(0.5 * (a + b))  # the odometry at 0.35 s (yaw 1.05: no seam between)
        want = pose_of(mat(*fix) @ np.linalg.inv(mat(*at)) @ mat(*p))
        assert close(got, want)
    # a second fix that says the robot is 0.3 m further east than the composition: a jump of
    # 0.3 m, and the map pose now is the new fix's composition
    now = loc.map_pose()
    then = pose_of(mat(*fix) @ np.linalg.inv(mat(*at)) @ mat(*odom[9][1]))
    jump = loc.fix(0.9, (then[0] + 0.3, then[1], then[2]))
    assert jump == pytest.approx(0.3) and close(loc.map_pose(), (now[0] + 0.3, now[1], now[2]))


def test_a_fix_before_any_odometry_is_applied_with_the_first_and_travel_counts_from_a_fix():
    loc = Localizer()
    assert loc.fix(5.0, (1.0, 1.0, 0.0)) == 0.0 and loc.map_pose() is None
    assert close(loc.odometry(5.1, (10.0, 0.0, 0.0)), (1.0, 1.0, 0.0))
    for k in range(1, 6):
        loc.odometry(5.1 + 0.1 * k, (10.0 + 0.1 * k, 0.0, 0.0))
    assert loc.travel == pytest.approx(0.5)
    loc.fix(5.4, (1.3, 1.0, 0.0))  # its stamp 0.2 m of odometry before now
    assert loc.travel == pytest.approx(0.2)


def test_travel_and_jumps_are_planar_distances_and_fixes_are_counted():
    """Odometry from (0, 0) to (0.3, 0.4) to (0.3, 1.0): 0.5 m, then 0.6 m more (hypot by
    hand). The first fix, (2, 3) at the start, puts the odom frame at (2, 3) in the map: the
    pose now is (2.3, 4.0). A second fix stamped at the (0.3, 0.4) pose says (2.6, 3.8) there,
    so the pose now becomes (2.6, 4.4): a jump of hypot(0.3, 0.4) = 0.5 m, and the travel since
    its stamp is the last leg's 0.6 m."""
    loc = Localizer()
    assert (loc.fixes, loc.travel, loc.last_jump) == (0, 0.0, 0.0)
    loc.odometry(1.0, (0.0, 0.0, 0.0))
    assert loc.fix(1.0, (2.0, 3.0, 0.0)) == 0.0 and loc.fixes == 1
    loc.odometry(1.1, (0.3, 0.4, 0.0))
    assert loc.travel == pytest.approx(0.5)
    loc.odometry(1.2, (0.3, 1.0, 0.0))
    assert loc.travel == pytest.approx(1.1)
    assert close(loc.map_pose(), (2.3, 4.0, 0.0))
    assert loc.fix(1.1, (2.6, 3.8, 0.0)) == pytest.approx(0.5)
    assert loc.last_jump == pytest.approx(0.5) and loc.fixes == 2
    assert close(loc.map_pose(), (2.6, 4.4, 0.0))
    assert loc.travel == pytest.approx(0.6)


def test_a_relocalisation_is_a_jump_over_the_limit_and_a_lost_localiser_is_travel_over_its():
    loc = Localization(relocalization_jump=0.15, map_pose_travel=1.0)
    assert loc.pose() is None and not loc.lost()
    loc.odometry(np.array([0.0, 0.0, 0.0, 1.0, 0.0]), 1.0)
    assert not loc.fix(np.array([2.0, 3.0, 0.0, 1.0, 0.05]), 1.0)  # the first: no jump
    assert loc.pose() == pytest.approx([2.0, 3.0, 0.0, 1.0, 0.05])
    assert not loc.fix(np.array([2.1, 3.0, 0.0, 1.0, 0.05]), 1.0)  # 0.1 m: a correction
    assert loc.fix(np.array([2.4, 3.0, 0.0, 1.0, 0.05]), 1.0)  # 0.3 m: relocalised
    assert loc.relocalizations == 1
    for k in range(1, 12):
        loc.odometry(np.array([0.1 * k, 0.0, 0.0, 1.0, 0.0]), 1.0 + 0.1 * k)
        assert loc.lost() == (0.1 * k > 1.0 + 1e-9), k
    assert loc.status().level == 1 and "1.10 m" in loc.status().message


# -- the session: odometry on `pose`, a latched localiser on `map_pose` -------------------------

ROOM = """
tdavq_planner:
  ros__parameters:
    task:
      kind: maze
      unit: 0.5
      step: 1.0
      goal: [7.0, 0.0, 8.0, 6.0]
      workspace: [0.0, 0.0, 8.0, 6.0]
    run:
      trials: 100
      max_steps: 50
"""


class Clock:
    def __init__(self) -> None:
        self.t = 10.0

    def __call__(self) -> float:
        return self.t


def session(tmp_path, **settings):
    from tdavq_ros.training import run_config
    from tdavq_ros.training.online import OnlineSession
    from tdavq_ros.training.online_status import Hooks
    from tdavq_ros.training.settings import PlannerSettings

    (tmp_path / "room.yaml").write_text(ROOM)
    cfg = run_config.load(tmp_path / "room.yaml")
    s = PlannerSettings(save_path=str(tmp_path / "run.npz"), map_pose=True, control_rate=10.0,
                        reset_mode="none", drive="differential", speed=0.5,
                        **settings)  # fmt: skip
    clock, logs, decisions = Clock(), [], []
    hooks = Hooks(info=logs.append, warn=logs.append, decision=decisions.append)
    ses = OnlineSession(cfg, s, lockstep=False, call_reset=lambda: None,
                        cancel_reset=lambda f: None, hooks=hooks, wall=clock,
                        background=False)  # fmt: skip
    return ses, clock, logs, decisions


def odom(ses, clock, x, y, yaw=0.0, dt=0.1):
    clock.t += dt
    return ses.on_input("pose", "odom", np.array([x, y, yaw, 1.0, 0.0]), clock.t, clock.t)


def fix(ses, clock, x, y, yaw=0.0, std=0.05, frame="map", stamp=None):
    v = np.array([x, y, yaw, 1.0, std])
    return ses.on_input("map_pose", frame, v, clock.t if stamp is None else stamp, clock.t)


def test_no_pose_before_the_first_fix_then_the_robot_moves_on_odometry_alone(tmp_path):
    """Odometry alone gives no pose: nothing moves, and /diagnostics says the localiser has not
    spoken. The first (latched) fix gives one at once, in the map frame; from then on the
    odometry carries it, and the robot moves without another fix (AMCL would give none while
    it stands)."""
    ses, clock, logs, decisions = session(tmp_path)
    ses.activate()
    for _ in range(5):
        odom(ses, clock, 0.0, 0.0)
        assert ses.tick(clock.t) == (0.0, 0.0, 0.0)
    assert ses.trainer.phase is Phase.WAITING
    st = {s.name: s for s in ses.statuses()}
    assert "no localiser pose yet" in st["localization"].message
    assert "map_pose" in st["inputs"].values["silent"]
    fix(ses, clock, 1.25, 0.75, math.pi / 2)  # the robot is at (1.25, 0.75) m, facing north
    odom(ses, clock, 0.0, 0.0)
    v = ses.tick(clock.t)
    assert ses.trainer.phase is Phase.RUNNING
    assert ses.lattice.nearest(1.3, 0.8) == pytest.approx((1.25, 0.75))
    moving = 0
    for k in range(1, 46):  # 0.02 m a period along its own x (north), 0.9 m in all
        odom(ses, clock, 0.02 * k, 0.0)
        v = ses.tick(clock.t)
        moving += v != (0.0, 0.0, 0.0)
    assert moving > 30 and ses.latest["pose"][:2] == pytest.approx([1.25, 0.75 + 0.02 * 45])
    assert not ses.silent


def test_a_fix_is_judged_by_the_gate_and_one_it_rejects_never_moves_the_pose(tmp_path):
    ses, clock, logs, decisions = session(tmp_path, max_pose_std=0.3)
    ses.activate()
    odom(ses, clock, 0.0, 0.0)
    fix(ses, clock, 1.25, 0.75, std=0.5)  # lost: its 0.5 m exceeds max_pose_std
    fix(ses, clock, 1.25, 0.75, frame="odom")  # the wrong frame
    fix(ses, clock, 30.0, 0.75)  # outside the map's workspace
    assert ses.gate.rejected["uncertain"] == ses.gate.rejected["frame"] == 1
    assert ses.gate.rejected["workspace"] == 1 and ses.loc.loc.map_odom is None
    fix(ses, clock, 1.25, 0.75)
    odom(ses, clock, 0.1, 0.0)
    assert ses.latest["pose"][:2] == pytest.approx([1.35, 0.75])


def test_a_relocalisation_ends_the_move_and_nothing_is_learnt_from_the_jump(tmp_path):
    """A fix 0.4 m from the composed pose (relocalization_jump 0.15) ends the running move as
    `relocalized`; the learner takes no step for it (its Q values and step counts unchanged)
    and the trial goes on from the new pose with a new move. A 0.05 m correction only
    restarts the running move's windows."""
    ses, clock, logs, decisions = session(tmp_path)
    ses.activate()
    odom(ses, clock, 0.0, 0.0)
    fix(ses, clock, 1.25, 0.75, math.pi / 2)
    odom(ses, clock, 0.0, 0.0)
    ses.tick(clock.t)
    for k in range(1, 4):
        odom(ses, clock, 0.0, 0.0, 0.05 * k)
        ses.tick(clock.t)
    a = ses.agent
    q, steps, trial = a.q.copy(), a.total_steps, a.trial
    move = ses.motion.move
    fix(ses, clock, 1.30, 0.75, math.pi / 2 + 0.15)  # 0.05 m: a correction
    assert ses.motion.move is move and not decisions
    fix(ses, clock, 1.70, 0.75, math.pi / 2 + 0.15)  # 0.4 m: relocalised
    assert decisions[-1].outcome == "relocalized" and ses.motion.counts["relocalized"] == 1
    assert ses.motion.move is not None and ses.motion.move is not move
    assert (a.total_steps, a.trial) == (steps, trial) and np.array_equal(a.q, q)
    assert ses.latest["pose"][:2] == pytest.approx([1.70, 0.75])
    assert ses.motion.move.x0 == pytest.approx(1.70) and ses.trainer.phase is Phase.RUNNING
    assert any("relocalised by 0.40 m" in m for m in logs)


@pytest.mark.parametrize("traces, keep", [("keep", True), ("clear", False), (None, False)])
def test_a_relocalisation_keeps_or_clears_the_traces_as_relocation_traces_says(tmp_path, traces,
                                                                              keep):  # fmt: skip
    """relocation_traces reaches the learner's relocate (default clear), and a change at run
    time applies to the next jump."""
    ses, clock, logs, decisions = session(tmp_path, **({} if traces is None else
                                                       {"relocation_traces": traces}))  # fmt: skip
    seen = []
    relocate = ses.agent.relocate
    ses.agent.relocate = lambda x, keep_traces=False: seen.append(keep_traces) or relocate(
        x, keep_traces)  # fmt: skip
    ses.activate()
    odom(ses, clock, 0.0, 0.0)
    fix(ses, clock, 1.25, 0.75, math.pi / 2)
    odom(ses, clock, 0.0, 0.0)
    ses.tick(clock.t)
    fix(ses, clock, 1.70, 0.75, math.pi / 2)  # 0.45 m: relocalised
    assert seen == [keep]
    ses.apply("relocation_traces", "keep" if not keep else "clear")
    fix(ses, clock, 1.25, 0.75, math.pi / 2)  # and back
    assert seen == [keep, not keep]


def test_a_localiser_silent_over_map_pose_travel_stops_the_robot_and_a_fix_restarts(tmp_path):
    """Time alone never stops the robot (a localiser speaks only on motion); travel does: past
    map_pose_travel (1 m) of odometry since the last fix the localiser is taken to be gone."""
    ses, clock, logs, decisions = session(tmp_path, map_pose_travel=1.0)
    ses.activate()
    odom(ses, clock, 0.0, 0.0)
    fix(ses, clock, 1.25, 0.75)
    for _ in range(50):  # 5 s standing still, no fix: not silent
        odom(ses, clock, 0.0, 0.0)
        ses.tick(clock.t)
    assert not ses.silent and ses.trainer.phase is Phase.RUNNING
    for k in range(1, 13):
        odom(ses, clock, 0.1 * k, 0.0)
        v = ses.tick(clock.t)
    assert ses.silent == ["map_pose"] and v == (0.0, 0.0, 0.0)
    assert ses.trainer.results[-1].end == "aborted"
    fix(ses, clock, 2.45, 0.75)
    odom(ses, clock, 1.2, 0.0)
    ses.tick(clock.t)
    assert not ses.silent


def test_the_scan_a_move_reads_is_moved_by_the_odometry_since_its_stamp(tmp_path):
    """A scan taken facing east with a wall 1 m ahead, read after the base turned to face
    north: the wall is to its right, not ahead (the raw scan turned by the new yaw would put
    it ahead)."""
    from tdavq_ros.training.motion import Scan

    ses, clock, logs, decisions = session(tmp_path, stop_distance=0.3, robot_radius=0.1)
    odom(ses, clock, 0.0, 0.0, 0.0)
    fix(ses, clock, 1.25, 0.75, 0.0)
    a = np.radians(np.arange(-180, 180))
    r = np.where(np.abs(a) < 1.0, 1.0 / np.cos(a), np.inf)
    t_scan = clock.t
    ses.on_input("range", "base_scan", Scan(-math.pi, math.radians(1), 0.05, 10.0, r), t_scan,
                 t_scan)  # fmt: skip
    for k in range(1, 11):
        odom(ses, clock, 0.0, 0.0, k * math.pi / 20)  # turning left to north
    sc = ses.scan()
    assert sc.ahead(0.0, 0.1) == math.inf  # north: clear
    assert sc.ahead(-math.pi / 2, 0.1) == pytest.approx(1.0, abs=0.02)  # east, to its right


def test_the_localisers_limits_apply_at_run_time(tmp_path):
    ses, clock, logs, decisions = session(tmp_path)
    for name, value in (("relocalization_jump", 0.4), ("map_pose_travel", 3.0)):
        assert ses.check(name, value) is None
        ses.apply(name, value)
    assert (ses.loc.jump_limit, ses.loc.travel_limit) == (0.4, 3.0)
    assert "relocalization_jump" in ses.check("relocalization_jump", 0.0)
