"""The planner's services and latched outputs carry the real codebook (real processes)."""

from __future__ import annotations

import numpy as np
import rostest_util
from diagnostic_msgs.msg import DiagnosticArray
from rostest_util import new_domain, probe_node, spin_until, start
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from tdavq_ros.bags.layouts import snapshot_from_msg
from tdavq_ros.core import TDAVQ, load, save
from tdavq_ros.nodes import ros_io
from tdavq_ros.training import run_config


def mergeable_checkpoint(path):
    """Four codewords (SI) in two pairs of neighbours with identical profiles: one merge pass
    leaves the two midpoints (worked out here: (1.0, 1.0)-(1.5, 1.0) -> (1.25, 1.0), and
    (4.0, 4.0)-(4.0, 4.5) -> (4.0, 4.25))."""
    cfg = run_config.load("open_maze").learner
    cw = np.array([[1.0, 1.0], [1.5, 1.0], [4.0, 4.0], [4.0, 4.5]])
    q = np.array([[0.3, 0.1, 0.0, 0.0]] * 2 + [[-0.2, 0.0, 0.4, 0.0]] * 2)
    save(TDAVQ.from_arrays(cfg, cw, q, seed=0), path)


def call(node, ex, name):
    return rostest_util.call(node, ex, Trigger, name, Trigger.Request())


def test_merge_save_snapshot_markers_and_diagnostics_carry_the_codebook(tmp_path):
    dom = new_domain()
    start_ck, save_path = tmp_path / "start.npz", tmp_path / "saved.npz"
    mergeable_checkpoint(start_ck)
    pl = start("planner", ["-p", f"checkpoint:={start_ck}", "-p", f"save_path:={save_path}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            snaps, markers, diags = [], [], []
            node.create_subscription(Float64MultiArray, "/tdavq_planner/snapshot", snaps.append,
                                     ros_io.LATCHED_QOS)  # fmt: skip
            node.create_subscription(MarkerArray, "/tdavq_planner/codebook", markers.append,
                                     ros_io.LATCHED_QOS)  # fmt: skip
            node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
            r = call(node, ex, "/tdavq_planner/merge")  # no driver: between trials, merge now
            assert r.success and r.message == "merged now: cells before 4, after 2", r.message
            assert spin_until(ex, lambda: snaps and markers, 10)
            cw, q, scale = snapshot_from_msg(snaps[-1])
            np.testing.assert_allclose(sorted(map(tuple, cw)), [(1.25, 1.0), (4.0, 4.25)])
            pts = next(m for m in markers[-1].markers if m.ns == "codewords").points
            assert sorted((p.x, p.y) for p in pts) == [(1.25, 1.0), (4.0, 4.25)]
            r = call(node, ex, "/tdavq_planner/save")
            assert r.success and "saved" in r.message and "(2 cells)" in r.message, r.message

            def cells() -> str | None:
                for s in diags[-1].status:
                    if s.name.endswith("learner"):
                        return {kv.key: kv.value for kv in s.values}["cells"]
                return None

            assert spin_until(ex, lambda: diags and cells() == "2", 5)
    finally:
        pl.stop()
    a = load(save_path)
    np.testing.assert_allclose(sorted(map(tuple, a.codewords)), [(1.25, 1.0), (4.0, 4.25)])
    np.testing.assert_allclose(
        sorted(map(tuple, a.q)), [(-0.2, 0.0, 0.4, 0.0), (0.3, 0.1, 0.0, 0.0)]
    )
    assert "starting from" in pl.output()


def test_codebook_markers_reach_a_viewer_who_subscribes_after_they_changed(tmp_path):
    """Markers are built only for a subscriber (they cost a tick milliseconds): a merge made
    while nobody subscribes to ~/codebook leaves them stale, and a viewer who subscribes
    afterwards gets the merged codebook (2 cells) from the 1 Hz catch-up, not nothing and not
    the 4 cells of the start."""
    dom = new_domain()
    start_ck = tmp_path / "start.npz"
    mergeable_checkpoint(start_ck)
    pl = start("planner", ["-p", f"checkpoint:={start_ck}", "-p",
                           f"save_path:={tmp_path / 'saved.npz'}"], dom,
               tmp_path / "planner.log")  # fmt: skip
    try:
        with probe_node(dom) as (node, ex):
            r = call(node, ex, "/tdavq_planner/merge")
            assert r.success and "after 2" in r.message, r.message
            markers: list[MarkerArray] = []
            node.create_subscription(MarkerArray, "/tdavq_planner/codebook", markers.append,
                                     ros_io.LATCHED_QOS)  # fmt: skip
            assert spin_until(ex, lambda: markers, 10), "no markers for a late subscriber"
            pts = next(m for m in markers[-1].markers if m.ns == "codewords").points
            assert sorted((p.x, p.y) for p in pts) == [(1.25, 1.0), (4.0, 4.25)]
    finally:
        pl.stop()


def test_checkpoint_that_does_not_exist_is_named_and_exit_2(tmp_path):
    p = start("planner", ["-p", f"checkpoint:={tmp_path / 'nope.npz'}"], new_domain(),
              tmp_path / "planner.log")  # fmt: skip
    try:
        code = p.p.wait(30)
    finally:
        p.stop()
    assert code == 2 and "nope.npz" in p.output() and "Traceback" not in p.output()
