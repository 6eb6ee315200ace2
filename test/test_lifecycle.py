"""The planner as a well-behaved ROS 2 node, through the standard services of a real process:
every lifecycle transition, parameters that apply or refuse, Odometry input, speed limits."""

from __future__ import annotations

import math

import pytest
import rostest_util
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist, TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rostest_util import new_domain, probe_node, spin_for, spin_until, start
from standin import StandInDriver, box_task
from std_msgs.msg import Float64MultiArray

from tdavq_ros.core import load
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.trial_log import read_metrics

NODE = "/tdavq_planner"


def call(node, ex, srv_type, name, req, timeout=20.0):
    return rostest_util.call(node, ex, srv_type, name, req, timeout)


def state(node, ex) -> str:
    return call(node, ex, GetState, f"{NODE}/get_state", GetState.Request()).current_state.label


def transition(node, ex, tid: int) -> bool:
    req = ChangeState.Request()
    req.transition.id = tid
    return call(node, ex, ChangeState, f"{NODE}/change_state", req).success


def set_params(node, ex, **values):
    req = SetParameters.Request()
    req.parameters = [
        Parameter(k.replace("__", "."), value=v).to_parameter_msg() for k, v in values.items()
    ]
    return call(node, ex, SetParameters, f"{NODE}/set_parameters", req).results


def listen_trials(node) -> list:
    trials: list = []
    node.create_subscription(
        Float64MultiArray, f"{NODE}/trial", lambda m: trials.append(list(m.data)),
        ros_io.LOCKSTEP_QOS,
    )  # fmt: skip
    return trials


def moving(cmds, since=0) -> bool:
    return any(math.hypot(vx, vy) > 0 for _, vx, vy in cmds[since:])


def test_every_transition_through_the_lifecycle_services(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=30)
    save = tmp_path / "run.npz"
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                           "autostart:=false", "-p", f"save_path:={save}", "-p",
                           "resume:=true"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node)
            trials = listen_trials(node)
            assert state(node, ex) == "unconfigured"
            spin_for(ex, 1.0)
            assert drv.cmds == []  # unconfigured: no command at all
            assert transition(node, ex, Transition.TRANSITION_CONFIGURE)
            assert state(node, ex) == "inactive"
            spin_for(ex, 1.0)
            assert not moving(drv.cmds)  # inactive: nothing moves
            assert transition(node, ex, Transition.TRANSITION_ACTIVATE)
            assert state(node, ex) == "active"
            assert spin_until(ex, lambda: moving(drv.cmds) and len(trials) >= 2, 30)
            n = len(drv.cmds)
            assert spin_until(ex, lambda: moving(drv.cmds, n), 10)  # in a trial
            assert transition(node, ex, Transition.TRANSITION_DEACTIVATE)
            assert state(node, ex) == "inactive"
            spin_for(ex, 0.3)
            n = len(drv.cmds)
            assert drv.cmds[-1][1:] == (0.0, 0.0)  # its last command was a stop
            spin_for(ex, 1.0)
            assert not moving(drv.cmds, n)
            done = len(trials)
            assert transition(node, ex, Transition.TRANSITION_ACTIVATE)
            assert spin_until(ex, lambda: len(trials) >= done + 1 and moving(drv.cmds, n), 30)
            assert transition(node, ex, Transition.TRANSITION_DEACTIVATE)
            assert transition(node, ex, Transition.TRANSITION_CLEANUP)
            assert state(node, ex) == "unconfigured"
            saved = load(save).trial
            assert saved >= done + 1
            assert transition(node, ex, Transition.TRANSITION_CONFIGURE)  # resumes the run
            assert transition(node, ex, Transition.TRANSITION_INACTIVE_SHUTDOWN)
            assert state(node, ex) == "finalized"
    finally:
        pl.stop()
    ends = list(read_metrics(tmp_path / "run.trials.csv")["end"])
    assert "aborted" in ends  # the deactivated trial: ended without learning from the pause
    assert len(ends) == saved


def test_configure_fails_with_the_reason_and_the_node_stays_up(tmp_path):
    dom = new_domain()
    pl = start("planner", ["-p", "autostart:=false", "-p", "learner.bump_rule:=bounce"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            assert not transition(node, ex, Transition.TRANSITION_CONFIGURE)
            assert state(node, ex) == "unconfigured" and pl.p.poll() is None
    finally:
        pl.stop()
    assert "configure failed" in pl.output() and "bump_rule" in pl.output()


def test_parameters_apply_at_once_or_are_refused_with_the_reason(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=30)
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                           "speed:=2.0"], dom, tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node)
            trials = listen_trials(node)
            assert spin_until(ex, lambda: moving(drv.cmds), 30), pl.output()
            speeds = {round(math.hypot(vx, vy), 6) for _, vx, vy in drv.cmds} - {0.0}
            assert speeds == {2.0}
            (r,) = set_params(node, ex, max_speed=0.5)
            assert r.successful
            n = len(drv.cmds)
            spin_for(ex, 1.0)
            speeds = {round(math.hypot(vx, vy), 6) for _, vx, vy in drv.cmds[n + 3 :]} - {0.0}
            assert speeds == {0.5}, speeds  # clamped at once
            refused = {
                "learner__alpha": 0.5,  # structural: read-only
                "save_path": "/etc/passwd",  # paths: no remote caller chooses a file
                "task__unit": 1.0,
                "learner__epsilon_end": 2.0,  # out of its range
                "learner__epsilon_schedule": "bogus",
                "use_sim_time": True,
            }
            for k, v in refused.items():
                (r,) = set_params(node, ex, **{k: v})
                assert not r.successful and r.reason, k
            (r,) = set_params(node, ex, learner__alpha=0.5)
            assert "read-only" in r.reason
            (r,) = set_params(node, ex, learner__epsilon_schedule="bogus")
            assert "epsilon_schedule" in r.reason
            rs = set_params(node, ex, learner__epsilon_end=0.0, learner__rho=0.2)
            assert len(rs) == 2 and all(r.successful for r in rs)
            n = len(trials)
            assert spin_until(ex, lambda: len(trials) >= n + 1, 30)
            (r,) = set_params(node, ex, max_trials=int(trials[-1][0]) + 1)
            assert r.successful
            assert spin_until(ex, lambda: len(trials) >= n + 2, 30)
            k = len(trials)
            spin_for(ex, 1.5)
            assert len(trials) == k  # the budget applies: done, no more trials
            n = len(drv.cmds)
            spin_for(ex, 0.5)
            assert not moving(drv.cmds, n)
    finally:
        pl.stop()
    log = pl.output()
    assert "parameter max_speed = 0.5 applied" in log and "learner.rho = 0.2 applied" in log


def test_odometry_input_and_plain_twist_output(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=30)
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                           "pose_type:=odometry", "-p", "stamped:=false"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom, "base") as (node, ex):
            pub = node.create_publisher(Odometry, "pose", ros_io.SENSOR_QOS)
            got = []
            node.create_subscription(Twist, "cmd_vel", got.append, ros_io.COMMAND_QOS)
            pos = [1.0, 1.0]

            def send():
                m = Odometry()
                m.header.stamp = node.get_clock().now().to_msg()
                m.header.frame_id, m.child_frame_id = "map", "base_link"
                m.pose.pose.position.x, m.pose.pose.position.y = pos
                pub.publish(m)

            node.create_timer(0.01, send)
            assert spin_until(ex, lambda: any(t.linear.x or t.linear.y for t in got), 30), (
                pl.output()
            )
    finally:
        pl.stop()


def test_a_localiser_that_speaks_as_nav2_amcl_does_never_holds_the_robot(tmp_path):
    """map_pose: true, against a probe that is odometry and AMCL as nav2_amcl publishes: one
    fix, latched (reliable, transient local), sent before the planner exists, then a new one
    only after the odometry has moved 0.25 m since the last (update_min_d), each stamped with
    the odometry pose it was taken at; the odometry integrates the planner's commands at 100 Hz
    (a holonomic base in a 10 m box, 1.25 m from its corner in the map). A planner that missed
    the latched fix would stand for ever (no map pose, so no motion to bring another); one
    that waited for a fix to move would stop after 0.25 m. It goes 3 m (twelve fixes and
    more), and since each fix agrees with the odometry composed onto the last, none is a
    relocalisation."""
    from diagnostic_msgs.msg import DiagnosticArray

    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=30)
    origin = (1.25, 1.25)  # the odom frame's origin in the map
    with probe_node(dom, "amcl") as (node, ex):
        amcl = node.create_publisher(PoseWithCovarianceStamped, "map_pose", ros_io.LATCHED_QOS)
        odom = node.create_publisher(Odometry, "pose", ros_io.SENSOR_QOS)
        pos, vel = [0.0, 0.0], [0.0, 0.0]
        sent = {"fixes": 0, "at": (0.0, 0.0), "travel": 0.0}

        def fix(stamp) -> None:
            m = PoseWithCovarianceStamped()
            m.header.stamp, m.header.frame_id = stamp, "map"
            m.pose.pose.position.x, m.pose.pose.position.y = origin[0] + pos[0], origin[1] + pos[1]
            m.pose.pose.orientation.w = 1.0
            amcl.publish(m)
            sent["fixes"] += 1
            sent["at"] = (pos[0], pos[1])

        def on_cmd(m) -> None:
            vel[:] = m.twist.linear.x, m.twist.linear.y

        def tick() -> None:
            x = min(max(pos[0] + 0.01 * vel[0], -1.0), 8.5)  # the box's walls
            y = min(max(pos[1] + 0.01 * vel[1], -1.0), 8.5)
            sent["travel"] += math.hypot(x - pos[0], y - pos[1])
            pos[:] = x, y
            stamp = node.get_clock().now().to_msg()
            m = Odometry()
            m.header.stamp = stamp
            m.header.frame_id, m.child_frame_id = "odom", "base_link"
            m.pose.pose.position.x, m.pose.pose.position.y = pos
            m.pose.pose.orientation.w = 1.0
            odom.publish(m)
            if math.hypot(pos[0] - sent["at"][0], pos[1] - sent["at"][1]) >= 0.25:
                fix(stamp)  # AMCL's update_min_d: only once the base has moved

        fix(node.get_clock().now().to_msg())  # once, latched, before the planner exists
        node.create_subscription(TwistStamped, "cmd_vel", on_cmd, ros_io.COMMAND_QOS)
        loc = {}

        def on_diag(m) -> None:
            for st in m.status:
                if st.name.endswith("localization"):
                    loc.update({kv.key: kv.value for kv in st.values})

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        node.create_timer(0.01, tick)
        pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                               "pose_type:=odometry", "-p", "map_pose:=true", "-p",
                               "reset_mode:=none", "-p", "speed:=1.0", "-p",
                               f"save_path:={tmp_path / 'ck.npz'}"], dom,
                   tmp_path / "planner.log")  # fmt: skip
        try:
            assert spin_until(ex, lambda: sent["travel"] > 0.0, 20), pl.output()  # it moves
            assert spin_until(ex, lambda: sent["travel"] >= 3.0, 60), (sent, pl.output())
            assert spin_until(ex, lambda: int(loc.get("fixes", 0)) >= 12, 10), (loc, sent)
        finally:
            pl.stop()
    assert sent["fixes"] >= 13 and loc["relocalizations"] == "0", (loc, sent)


@pytest.mark.parametrize("arg", ["learner.alpha:=7.0", "nonsense_param:=1", "reset_mode:=homing"])
def test_bad_or_unknown_parameter_exits_2_with_its_name_and_no_traceback(tmp_path, arg):
    p = start("planner", ["-p", arg], new_domain(), tmp_path / "planner.log")
    try:
        code = p.p.wait(30)
    finally:
        p.stop()
    out = p.output()
    assert code == 2, out
    assert arg.split(":=")[0] in out and "Traceback" not in out, out


def test_decisions_follow_the_poses_not_the_control_ticks(tmp_path):
    """A driver that publishes its pose at 10 Hz to a 50 Hz planner: commands go out at 50 Hz,
    but a move ends only when a pose shows it done, so a trial of 8 decisions lasts about 8
    poses (0.8 s), not 8 ticks (0.16 s)."""
    import itertools
    import time

    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=8)
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node)
            drv.timer.cancel()
            drv.timer = node.create_timer(0.1, drv.publish)  # 10 Hz poses
            ends = []
            node.create_subscription(Float64MultiArray, f"{NODE}/trial",
                                     lambda m: ends.append(time.monotonic()),
                                     ros_io.LOCKSTEP_QOS)  # fmt: skip
            assert spin_until(ex, lambda: len(ends) >= 5, 60), pl.output()
            gap = sorted(b - a for a, b in itertools.pairwise(ends[1:]))[1]
            stamps = [c[0] for c in drv.cmds[-100:]]
            rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    finally:
        pl.stop()
    assert gap >= 0.6, gap
    assert rate == pytest.approx(50.0, rel=0.15)


class PhaseDriver:
    """A base for the inactive-phase test: integrates its commands at 50 Hz (holonomic:
    linear.x, linear.y; differential: linear.x along its yaw, angular.z), publishes its pose
    with the yaw, records every command and every reset call (wall times); its reset answers
    at once, or (``hold``) only when the test releases it, so a reset can be caught running."""

    def __init__(self, node, differential: bool) -> None:
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from rclpy.callback_groups import ReentrantCallbackGroup
        from std_srvs.srv import Trigger

        self.node, self.diff = node, differential
        self.x, self.y, self.yaw = 1.25, 1.25, 0.0
        self.v = (0.0, 0.0, 0.0)
        self.cmds: list[tuple[float, float, float, float]] = []  # (wall, vx, vy, wz)
        self.resets: list[float] = []
        self.hold = False
        self.pending: list = []
        self.quiet = 0.0  # s without a pose after each reset (the planner waits between trials)
        self.quiet_until = 0.0
        self.pub = node.create_publisher(PoseStamped, "pose", ros_io.SENSOR_QOS)
        self._msg = PoseStamped()
        self._msg.header.frame_id = "map"
        node.create_subscription(TwistStamped, "cmd_vel", self.on_cmd, ros_io.COMMAND_QOS)
        node.create_service(Trigger, "/driver/home", self.home,
                            callback_group=ReentrantCallbackGroup())  # fmt: skip
        node.create_timer(0.02, self.tick)

    def on_cmd(self, m) -> None:
        import time

        t = m.twist
        self.v = (t.linear.x, t.linear.y, t.angular.z)
        self.cmds.append((time.monotonic(), *self.v))

    async def home(self, req, resp):
        import time

        from rclpy.task import Future

        self.resets.append(time.monotonic())
        if self.hold:
            f = Future()
            self.pending.append(f)
            await f
        self.x, self.y = 1.25, 1.25
        self.quiet_until = time.monotonic() + self.quiet
        resp.success = True
        return resp

    def release(self) -> None:
        for f in self.pending:
            f.set_result(None)
        self.pending = []

    def tick(self) -> None:
        import time

        dt = 0.02
        vx, vy, wz = self.v
        if self.diff:
            self.yaw = (self.yaw + wz * dt + math.pi) % (2 * math.pi) - math.pi
            vx, vy = vx * math.cos(self.yaw), vx * math.sin(self.yaw)
        self.x = min(max(self.x + vx * dt, 0.25), 9.75)
        self.y = min(max(self.y + vy * dt, 0.25), 9.75)
        if time.monotonic() < self.quiet_until:
            return
        m = self._msg
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.pose.position.x, m.pose.position.y = self.x, self.y
        m.pose.orientation.z, m.pose.orientation.w = math.sin(self.yaw / 2), math.cos(self.yaw / 2)
        self.pub.publish(m)

    def moving_since(self, t: float) -> bool:
        return any(w > t and (abs(vx) + abs(vy) + abs(wz)) > 0 for w, vx, vy, wz in self.cmds)


@pytest.mark.parametrize("drive", ["holonomic", "differential"])
def test_nothing_moves_and_no_reset_is_called_while_inactive_in_any_phase(tmp_path, drive):
    """Deactivated during a move (which aborts the trial), while a reset is running (it times
    out while inactive), and between trials (the reset done, the next trial not begun): from
    the deactivation until the activation's request the base gets no non-zero command and no
    reset call (a homing routine moves the robot); after activation the reset that was due is
    called (or retried) and motion resumes."""
    import time

    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=8)
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                           f"drive:={drive}", "-p", "speed:=2.5", "-p",
                           "rotate_to_heading_angular_vel:=8.0", "-p", "max_angular_accel:=0.0",
                           "-p", "reset_timeout:=0.5", "-p",
                           f"save_path:={tmp_path / 'ck.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = PhaseDriver(node, drive == "differential")
            trials = listen_trials(node)

            def inactive_window(what: str) -> None:
                """Deactivate, stay inactive 1.5 s, check, activate."""
                n_resets = len(drv.resets)  # a reset called from here on is one while inactive
                assert transition(node, ex, Transition.TRANSITION_DEACTIVATE), what
                since = time.monotonic() + 0.05  # a command already in flight may land
                spin_for(ex, 1.5)  # a held reset times out (0.5 s): no retry until active
                assert not drv.moving_since(since), (what, drv.cmds[-5:])
                assert len(drv.resets) == n_resets, what  # no reset (homing moves the robot)
                assert transition(node, ex, Transition.TRANSITION_ACTIVATE), what

            # 1. during a move
            assert spin_until(ex, lambda: drv.moving_since(0.0) and trials, 30), pl.output()
            t = time.monotonic()
            assert spin_until(ex, lambda: drv.moving_since(t), 10)
            n = len(drv.resets)
            inactive_window("move")
            assert spin_until(ex, lambda: len(drv.resets) > n, 10)  # the aborted trial's reset
            t = time.monotonic()
            assert spin_until(ex, lambda: drv.moving_since(t), 10), "resumed"
            # 2. while a reset is running
            drv.hold = True
            n = len(drv.resets)
            assert spin_until(ex, lambda: len(drv.resets) > n, 60), pl.output()
            inactive_window("reset running")
            assert spin_until(ex, lambda: len(drv.pending) >= 2, 10)  # retried once active
            drv.hold = False
            drv.release()
            t = time.monotonic()
            assert spin_until(ex, lambda: drv.moving_since(t), 10), "resumed"
            # 3. between trials: a trial ended, its reset answered, the next not yet begun (the
            # base sends no pose for 2 s after a reset, so the planner waits for one)
            drv.quiet = 2.0
            n = len(drv.resets)
            assert spin_until(ex, lambda: len(drv.resets) > n, 60), pl.output()
            spin_for(ex, 0.2)  # the answer is on its way back
            inactive_window("between trials")
            drv.quiet = 0.0
            t = time.monotonic()
            assert spin_until(ex, lambda: drv.moving_since(t), 10), "resumed"
    finally:
        pl.stop()


def test_the_writable_ros_parameters_are_exactly_the_run_time_settings(tmp_path):
    """Read through ROS from a running planner (list_parameters, describe_parameters): the
    parameters that are not read-only are the schema's run-time settings and nothing else
    (rclpy's own use_sim_time aside), with a few named both ways by hand; each descriptor
    carries its description and, for numbers, its range."""
    from rcl_interfaces.srv import DescribeParameters, ListParameters

    from tdavq_ros.core import schema
    from tdavq_ros.training import run_config
    from tdavq_ros.training.settings import PlannerSettings

    dom = new_domain()
    task = box_task(tmp_path / "box.yaml")
    pl = start("planner", ["--params-file", str(task), "-p", f"task_file:={task}", "-p",
                           "autostart:=false", "-p", f"save_path:={tmp_path / 'ck.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            names = call(node, ex, ListParameters, f"{NODE}/list_parameters",
                         ListParameters.Request()).result.names  # fmt: skip
            req = DescribeParameters.Request(names=list(names))
            descs = call(node, ex, DescribeParameters, f"{NODE}/describe_parameters",
                         req).descriptors  # fmt: skip
    finally:
        pl.stop()
    by_name = {d.name: d for d in descs}
    writable = {n for n, d in by_name.items() if not d.read_only} - {"use_sim_time"}
    want = {n for n, (_, sp) in schema.specs(PlannerSettings).items() if sp.runtime}
    want |= {f"learner.{n}" for n in schema.runtime(run_config.LearnerConfig)}
    want |= {f"run.{n}" for n in schema.runtime(run_config.RunParams)}
    assert writable == want
    assert {"speed", "max_speed", "learner.rho", "learner.epsilon_end", "run.merge_every",
            "stop_distance", "rotate_to_heading_angular_vel"} <= writable  # fmt: skip
    assert not {"task_file", "save_path", "checkpoint", "learner.alpha", "task.unit", "drive",
                "lockstep", "pose_type"} & writable  # fmt: skip
    assert by_name["control_rate"].floating_point_range[0].from_value == 0.1
    assert all(by_name[n].description for n in want)
