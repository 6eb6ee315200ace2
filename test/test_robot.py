"""Faults a real robot brings, injected with real processes on loopback DDS (own domain each):
a driver killed with SIGKILL, the planner killed with SIGKILL and resumed, a fuzzer, a reset
service that does not answer, a person in the loop, no reset at all, an unwritable checkpoint,
a callback that raises."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rostest_util
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.task import Future
from rostest_util import (
    BIN,
    matched,
    new_domain,
    probe_node,
    ros_env,
    spin_for,
    spin_until,
    start,
)
from standin import StandInDriver, box_task
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from tdavq_ros.bags.layouts import DECISION_FIELDS, table_rows
from tdavq_ros.core import load
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.trial_log import read_metrics

HERE = Path(__file__).resolve().parent


def diag(arr: DiagnosticArray, name: str) -> tuple[int, str, dict[str, str]]:
    for s in arr.status:
        if s.name.endswith(name):
            level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
            return level, s.message, {kv.key: kv.value for kv in s.values}
    raise KeyError(name)


def listen(node, trials: list, diags: list, cmds: list | None = None) -> None:
    node.create_subscription(
        Float64MultiArray, "/tdavq_planner/trial", lambda m: trials.append(list(m.data)),
        ros_io.LOCKSTEP_QOS,
    )  # fmt: skip
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    if cmds is not None:
        node.create_subscription(
            TwistStamped, "cmd_vel",
            lambda m: cmds.append((time.monotonic(), m.twist.linear.x, m.twist.linear.y)),
            ros_io.COMMAND_QOS,
        )  # fmt: skip


def planner(tmp_path: Path, dom: int, task: Path, *params: str, log: str = "planner.log"):
    args = ["-p", f"task_file:={task}", "--params-file", str(task)]
    for p in params:
        args += ["-p", p]
    return start("planner", args, dom, tmp_path / log)


def driver(tmp_path: Path, dom: int, *flags: str, log: str = "driver.log") -> subprocess.Popen:
    f = open(tmp_path / log, "w")
    return subprocess.Popen(
        [str(BIN / "python"), str(HERE / "standin.py"), *flags],
        env=ros_env(dom),
        stdout=f,
        stderr=subprocess.STDOUT,
    )


def moving(cmds, since: float) -> bool:
    return any(t > since and math.hypot(vx, vy) > 0 for t, vx, vy in cmds)


def test_driver_killed_stops_the_robot_aborts_the_trial_and_a_new_driver_resumes(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=40)
    save = tmp_path / "run.npz"
    pl = planner(tmp_path, dom, task, f"save_path:={save}")
    drv = driver(tmp_path, dom)
    try:
        with probe_node(dom) as (node, ex):
            trials, diags, cmds = [], [], []
            listen(node, trials, diags, cmds)
            assert spin_until(ex, lambda: len(trials) >= 2 and moving(cmds, 0), 30), pl.output()
            # kill it while a trial runs (just after one started moving the robot)
            t0 = time.monotonic()
            assert spin_until(ex, lambda: moving(cmds, t0), 10)
            k = len(read_metrics(tmp_path / "run.trials.csv")["end"])  # trials before the kill
            drv.kill()
            drv.wait(5)
            t_kill = time.monotonic()
            spin_for(ex, 1.0)
            after = [c for c in cmds if c[0] > t_kill + 0.3 + 0.1]  # input_timeout + 5 ticks
            assert after and all(vx == 0.0 and vy == 0.0 for _, vx, vy in after)
            stopped = min(t for t, vx, vy in cmds if t > t_kill and vx == vy == 0.0)
            assert stopped - t_kill <= 0.3 + 0.1
            n = len(trials)
            drv = driver(tmp_path, dom, log="driver2.log")
            assert spin_until(ex, lambda: len(trials) >= n + 2, 30), pl.output()
            assert moving(cmds, time.monotonic() - 5)
    finally:
        drv.kill()
        pl.stop()
    ends = list(read_metrics(tmp_path / "run.trials.csv")["end"])
    # the trial running at the kill (or, if one ended just then, the next) is aborted; a
    # driver's start-up can leave its own gap, which is aborted as well
    assert "aborted" in ends[k : k + 2], (k, ends)
    assert "input silent" in pl.output()


def test_planner_killed_with_sigkill_resumes_losing_at_most_one_trial(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=100.0, max_steps=25)
    save = tmp_path / "run.npz"
    logf = tmp_path / "run.trials.csv"
    params = (f"save_path:={save}", "resume:=true")
    pl = planner(tmp_path, dom, task, *params)
    try:
        with probe_node(dom, "driver") as (node, ex):
            StandInDriver(node)
            ok = spin_until(ex, lambda: logf.exists() and len(read_metrics(logf)["trial"]) >= 6, 40)
            assert ok, pl.output()
            pl.p.kill()  # SIGKILL, mid-trial or mid-write: whatever the moment is
            pl.p.wait(5)
            logged = read_metrics(logf)["trial"].tolist()
            saved = load(save).trial
            assert logged == list(range(1, len(logged) + 1))
            assert len(logged) - saved <= 1  # at most the trial whose write was in progress
            pl2 = planner(tmp_path, dom, task, *params, log="planner2.log")
            try:
                assert spin_until(ex, lambda: len(read_metrics(logf)["trial"]) >= saved + 3, 40)
            finally:
                pl2.stop()
    finally:
        pl.stop()
    after = read_metrics(logf)["trial"].tolist()
    assert after == list(range(1, len(after) + 1))  # continues, no trial twice
    assert f"resuming {save}: trial {saved}" in pl2.output()
    assert load(save).trial >= saved + 3


def test_a_fuzzer_flooding_the_inputs_cannot_hurt_the_learner(tmp_path):
    """Bad inputs of every kind among good ones, sent as fast as this process can (over 1000
    messages a second on a quiet machine; the rate is a benchmark's to assert, not this test's)
    for at least 4 s: the node stays up, every kind is counted by its reason, and the saved
    codebook holds only finite values inside the workspace."""
    dom = new_domain()
    task = box_task(tmp_path / "peg.yaml", rate=100.0, max_steps=50, kind="peg")
    save = tmp_path / "fuzz.npz"
    pl = planner(tmp_path, dom, task, f"save_path:={save}", "stale_after:=0.5")
    sent = dict.fromkeys(("good", "nan", "inf", "absurd", "frame", "old", "order", "future",
                          "wrench"), 0)  # fmt: skip
    try:
        with probe_node(dom, "fuzzer") as (node, ex):
            drv = StandInDriver(node, wrench=True)
            drv.timer.cancel()  # the fuzzer publishes instead
            trials, diags = [], []
            listen(node, trials, diags)
            rng = np.random.default_rng(0)
            kinds = list(sent)
            moves: list = []
            node.create_subscription(Float64MultiArray, "/tdavq_planner/decision",
                                     lambda m: moves.extend(table_rows(m, DECISION_FIELDS)),
                                     ros_io.LOCKSTEP_QOS)  # fmt: skip
            reasons = ("nan", "workspace", "frame", "stale", "future", "wrench", "order")

            def counted() -> dict[str, int]:
                _, _, v = diag(diags[-1], "inputs")
                return {k[9:]: int(x) for k, x in v.items() if k.startswith("rejected_")}

            def enough() -> bool:  # every reason counted, the learner kept deciding
                return bool(diags) and min(counted()[r] for r in reasons) > 0 and len(moves) > 20

            t0 = time.monotonic()
            n = 0
            # at least 4 s of flood, and on until it has done what it is for (a busy machine
            # drops more of a best-effort flood): a ceiling, not a fixed window
            while time.monotonic() - t0 < 4.0 or (not enough() and time.monotonic() - t0 < 60):
                now = node.get_clock().now()
                stamp = now.to_msg()
                kind = "good" if n % 2 == 0 else kinds[1 + int(rng.integers(len(kinds) - 1))]
                m = drv.pose_msg(stamp)
                w = WrenchStamped()
                w.header = m.header
                if kind == "nan":
                    m.pose.position.x = float("nan")
                elif kind == "inf":
                    m.pose.position.y = -math.inf
                elif kind == "absurd":
                    m.pose.position.x = 1e300 * (1 if rng.random() < 0.5 else -1)
                elif kind == "frame":
                    m.header.frame_id = "odom"
                elif kind == "old":
                    m.header.stamp = ros_io.s_to_stamp(now.nanoseconds * 1e-9 - 30.0)
                elif kind == "order":
                    m.header.stamp = ros_io.s_to_stamp(now.nanoseconds * 1e-9 - 0.2)
                elif kind == "future":
                    m.header.stamp = ros_io.s_to_stamp(now.nanoseconds * 1e-9 + 1e6)
                elif kind == "wrench":
                    w.wrench.force.y = 1e9
                w.header = m.header
                drv.wrench_pub.publish(w)
                drv.pose_pub.publish(m)
                sent[kind] += 1
                n += 1
                if n % 10 == 0:
                    ex.spin_once(timeout_sec=0)  # the commands, so the robot moves
            rate = n / (time.monotonic() - t0)
            assert pl.p.poll() is None, pl.output()
            assert enough(), (counted() if diags else "no diagnostics", len(moves), rate)
            spin_for(ex, 1.5)  # the next /diagnostics, after the last message
            got = counted()
            r = rostest_util.call(node, ex, Trigger, "/tdavq_planner/save", Trigger.Request(), 60)
            assert r.success, r
    finally:
        pl.stop()
    # every kind was seen and counted under its reason (best-effort QoS may drop a few); a bad
    # value is in one message (the pose, or the wrench), a bad header in both, since each
    # wrench carries its pose's header
    expect = {"nan": (("nan", "inf"), 1), "workspace": (("absurd",), 1),
              "frame": (("frame",), 2), "stale": (("old",), 2), "future": (("future",), 2),
              "wrench": (("wrench",), 1)}  # fmt: skip
    for reason, (kinds_, per_kind) in expect.items():
        assert 0 < got[reason] <= per_kind * sum(sent[k] for k in kinds_), (reason, got, sent)
    assert got["order"] > 0  # "order" messages, and those of a driver clock gone backwards
    a = load(save)
    assert np.all(np.isfinite(a.q)) and np.all(np.isfinite(a.codewords))
    xy = a.codewords[:, :2] / 0.5  # units
    assert np.all((xy >= -1.0) & (xy <= 21.0)), xy
    assert a.total_steps >= len(moves) - 1  # every decision seen was learnt from (one may be
    # the open trial's, which no checkpoint holds)


def _silent_reset_server(node, silent_calls: int):
    """/driver/home that never answers its first ``silent_calls`` requests."""
    calls = []
    never = Future()

    async def home(req, resp):
        calls.append(time.monotonic())
        if len(calls) <= silent_calls:
            await never  # no answer, ever
        resp.success = True
        return resp

    # its own reentrant group: a callback waiting for ever must not hold the node's other ones
    node.create_service(Trigger, "/driver/home", home, callback_group=ReentrantCallbackGroup())
    return calls


def test_reset_that_never_answers_is_retried_reported_and_recovers(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=20)
    pl = planner(tmp_path, dom, task, "reset_timeout:=0.3")
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node, reset=False)
            calls = _silent_reset_server(node, 3)
            trials, diags = [], []
            listen(node, trials, diags)
            assert spin_until(ex, lambda: len(calls) >= 2, 30), pl.output()
            assert spin_until(ex, lambda: diags and diag(diags[-1], "reset")[0] == 2, 5)
            level, msg, values = diag(diags[-1], "reset")
            assert "no answer in 0.3 s" in msg and int(values["failed_attempts"]) >= 1
            n_moving = len(drv.cmds)
            assert spin_until(ex, lambda: len(calls) >= 4, 30)
            assert all(vx == vy == 0.0 for _, vx, vy in drv.cmds[n_moving:])
            assert spin_until(ex, lambda: len(trials) >= 3, 30), pl.output()
            spin_for(ex, 1.2)
            assert diag(diags[-1], "reset")[0] == 0
    finally:
        pl.stop()
    # timeout 0.3 + back-off 0.25, 0.5, 1 s. A call never comes much before its time (the
    # arrival of the one before may have been late by some of the slack), and may come later
    # on a busy machine (a 0.05 s poll, the executor): 0.1 s early to 0.4 s late. A constant
    # back-off (0.55 each) or a quadrupling one (0.55, 1.3, 4.3) fails both ways.
    gaps = np.diff(calls[:4])
    want = np.array([0.55, 0.8, 1.3])
    assert np.all(gaps >= want - 0.1) and np.all(gaps <= want + 0.4), gaps


def test_operator_mode_waits_for_continue(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=15)
    pl = planner(tmp_path, dom, task, "reset_mode:=operator")
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node, reset=False)
            trials, diags = [], []
            listen(node, trials, diags)
            cont = node.create_client(Trigger, "/tdavq_planner/continue")
            assert cont.wait_for_service(20)
            spin_for(ex, rostest_util.SETTLE)  # the server matches this client's replies too
            assert spin_until(ex, lambda: len(trials) == 1, 30), pl.output()
            n = len(drv.cmds)
            spin_for(ex, 1.5)
            assert len(trials) == 1 and all(vx == vy == 0 for _, vx, vy in drv.cmds[n:])
            level, msg, _ = diag(diags[-1], "reset")
            assert level == 1 and "waiting for a person" in msg
            drv.pos = [2.0, 2.0]  # the person puts the robot back
            fut = cont.call_async(Trigger.Request())
            assert spin_until(ex, fut.done, 10) and fut.result().success
            assert spin_until(ex, lambda: len(trials) == 2, 30)
            # the summary and the wait for a person come from one callback: by the time the
            # summary is here, the planner waits again (refusals: the next test)
            fut = cont.call_async(Trigger.Request())
            assert spin_until(ex, fut.done, 10) and fut.result().success, fut.result().message
    finally:
        pl.stop()
    assert drv.resets == 0 and "waiting for a person" in pl.output()


def test_continue_refused_when_nobody_waits_and_reset_mode_none_runs_reset_free(tmp_path):
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=100.0, max_steps=15)
    pl = planner(tmp_path, dom, task, "reset_mode:=none")
    try:
        with probe_node(dom, "driver") as (node, ex):
            trials, diags = [], []
            listen(node, trials, diags)
            assert matched(node, ex, "/tdavq_planner/trial"), pl.output()  # it reads trial 1
            drv = StandInDriver(node, reset=False)
            assert spin_until(ex, lambda: len(trials) >= 4, 30), pl.output()
            cont = node.create_client(Trigger, "/tdavq_planner/continue")
            assert cont.wait_for_service(10)
            fut = cont.call_async(Trigger.Request())
            assert spin_until(ex, fut.done, 10)
            assert not fut.result().success and "not waiting" in fut.result().message
    finally:
        pl.stop()
    assert drv.resets == 0
    # back to back, no reset: each trial ends at the step limit or in the goal
    assert all(r[1] == 15 or r[3] == 1.0 for r in trials[:4]) and trials[3][0] == 4


def test_unwritable_checkpoint_is_reported_and_learning_goes_on(tmp_path):
    """The checkpoint's folder becomes a file mid-run (as root, permissions would not stop a
    write): every save fails, /diagnostics says so at ERROR, learning goes on; once the file
    is gone, the next save makes the folder again and saving works."""
    dom = new_domain()
    run = tmp_path / "run"
    task = box_task(tmp_path / "box.yaml", rate=100.0, max_steps=15)
    pl = planner(tmp_path, dom, task, f"save_path:={run / 'ck.npz'}")
    try:
        with probe_node(dom, "driver") as (node, ex):
            StandInDriver(node)
            trials, diags = [], []
            listen(node, trials, diags)
            assert spin_until(ex, lambda: len(trials) >= 2, 30), pl.output()
            # the planner makes the folder on every save, so it may be back between the move
            # and the write: move it again until the file wins (O_EXCL refuses a folder too)
            for k in range(50):
                run.rename(tmp_path / f"moved{k}")
                try:
                    fd = os.open(run, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    continue
                os.write(fd, b"not a folder any more")
                os.close(fd)
                break
            assert run.is_file()
            n = len(trials)
            assert spin_until(ex, lambda: len(trials) >= n + 3, 30)
            spin_for(ex, 1.2)
            level, msg, values = diag(diags[-1], "checkpoint")
            assert level == 2 and "not written" in msg and int(values["failures"]) >= 1, msg
            assert pl.p.poll() is None
            run.unlink()  # the planner's next save makes the folder again
            n = len(trials)
            assert spin_until(ex, lambda: len(trials) >= n + 2, 30)
            spin_for(ex, 1.2)
            assert diag(diags[-1], "checkpoint")[0] == 0
    finally:
        pl.stop()
    assert load(run / "ck.npz").trial >= n + 1
    assert "not written" in pl.output()


def test_a_save_path_that_cannot_be_written_at_start_stops_the_node_naming_it(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    p = start("planner", ["-p", f"save_path:={tmp_path / 'file' / 'ck.npz'}"], new_domain(),
              tmp_path / "planner.log")  # fmt: skip
    try:
        assert p.p.wait(30) == 2
    finally:
        p.stop()
    out = p.output()
    assert "save_path" in out and "cannot write the trial log" in out and "Traceback" not in out


def test_a_failing_callback_is_counted_the_robot_stopped_and_the_node_stays_up(tmp_path):
    """The planner in this process with its own context; a fault planted in its learner."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from tdavq_ros.nodes.planner import Planner

    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=30)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=dom)
    pn = Planner(
        context=ctx,
        parameter_overrides=[
            rclpy.parameter.Parameter("task_file", value=str(task)),
            rclpy.parameter.Parameter("save_path", value=str(tmp_path / "ck.npz")),
        ],
    )
    pex = SingleThreadedExecutor(context=ctx)
    pex.add_node(pn)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            pex.spin_once(timeout_sec=0.01)

    th = threading.Thread(target=spin)
    th.start()
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node)
            trials, diags = [], []
            listen(node, trials, diags)
            assert spin_until(ex, lambda: any(vx or vy for _, vx, vy in drv.cmds), 30)
            real = pn.session.trainer.observe

            def boom(obs, blocked=None):
                raise RuntimeError("planted fault")

            pn.session.trainer.observe = boom
            t0 = len(drv.cmds)
            spin_for(ex, 1.5)
            late = drv.cmds[t0 + 5 :]
            assert late and all(vx == vy == 0 for _, vx, vy in late)
            level, msg, values = diag(diags[-1], "faults")
            assert level == 2 and "planted fault" in msg and int(values["callback_errors"]) > 10
            pn.session.trainer.observe = real  # the fault clears: learning goes on
            n = len(trials)
            assert spin_until(ex, lambda: len(trials) > n, 30)
    finally:
        stop.set()
        th.join(5)
        pex.shutdown()
        pn.finish()
        pn.destroy_node()
        rclpy.try_shutdown(context=ctx)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))


def test_a_reset_service_that_appears_late_is_called_within_a_second_and_a_half(tmp_path):
    """No reset service for 5 s after the first trial: no failed attempt is counted, nothing
    moves; once it appears, the planner calls it at once (not after a back-off)."""
    dom = new_domain()
    task = box_task(tmp_path / "box.yaml", rate=50.0, max_steps=10)
    pl = planner(tmp_path, dom, task)
    try:
        with probe_node(dom, "driver") as (node, ex):
            drv = StandInDriver(node, reset=False)
            trials, diags = [], []
            listen(node, trials, diags)
            assert spin_until(ex, lambda: len(trials) >= 1, 30), pl.output()
            n_cmd = len(drv.cmds)
            spin_for(ex, 5.0)
            assert not any(vx or vy for _, vx, vy in drv.cmds[n_cmd:])
            level, msg, values = diag(diags[-1], "reset")
            assert "not available" in msg and values["failed_attempts"] == "0", msg
            calls = []

            def home(req, resp):
                calls.append(time.monotonic())
                resp.success = True
                return resp

            node.create_service(Trigger, "/driver/home", home)
            appeared = time.monotonic()
            assert spin_until(ex, lambda: calls, 10), pl.output()
            assert spin_until(ex, lambda: len(trials) >= 2, 30)
    finally:
        pl.stop()
    assert calls[0] - appeared <= 1.5, calls[0] - appeared
    assert "is there: calling it" in pl.output()
