"""Recording (our recorder, real processes) and analysis (of any rosbag2 bag)."""

from __future__ import annotations

import itertools
import math
import os
import signal
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rostest_util import new_domain, probe_node, spin_until, start
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from tdavq_ros.bags.analysis import BagError, analyze
from tdavq_ros.bags.layouts import DECISION_FIELDS, DECISION_FIELDS_6, TRIAL_FIELDS
from tdavq_ros.bags.mcap import mcap_is_complete, repair_mcap
from tdavq_ros.nodes import ros_io

N = 150


def _publish_all(node, ex, rec, n=N):
    pose_pub = node.create_publisher(PoseStamped, "/t/pose", ros_io.LOCKSTEP_QOS)
    arr_pub = node.create_publisher(Float64MultiArray, "/t/array", ros_io.LOCKSTEP_QOS)
    ok = spin_until(
        ex,
        lambda: pose_pub.get_subscription_count() > 0 and arr_pub.get_subscription_count() > 0,
        30,
    )
    assert ok, rec.output()
    sent = []
    for i in range(n):
        m = PoseStamped()
        m.header.frame_id = "map"
        m.pose.position.x, m.pose.position.y = float(i), float(-i) / 3
        pose_pub.publish(m)
        a = Float64MultiArray(data=[float(i), i * 0.5, np.pi])
        arr_pub.publish(a)
        sent.append((m.pose.position.x, m.pose.position.y, list(a.data)))
        if i % 20 == 0:
            ex.spin_once(timeout_sec=0.001)
    return sent


def _start_recorder(tmp_path, dom, *params):
    """The recorder on the two test topics into tmp_path/bag, with extra ``name:=value``s."""
    bag = tmp_path / "bag"
    args = ["-p", f"out:={bag}", "-p", "topics:=['/t/pose','/t/array']"]
    for p in params:
        args += ["-p", p]
    return start("recorder", args, dom, tmp_path / "rec.log"), bag


def _read_rosbags(bag):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    poses, arrays = [], []
    with Reader(bag) as r:
        for conn, _, raw in r.messages():
            m = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/t/pose":
                poses.append((m.pose.position.x, m.pose.position.y))
            elif conn.topic == "/t/array":
                arrays.append([float(v) for v in m.data])
    return poses, arrays


def _read_mcap(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (f,) = list(bag.glob("*.mcap"))
    poses, arrays = [], []
    with open(f, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, m in reader.iter_decoded_messages():
            if channel.topic == "/t/pose":
                poses.append((m.pose.position.x, m.pose.position.y))
            elif channel.topic == "/t/array":
                arrays.append(list(m.data))
    return poses, arrays


@pytest.mark.parametrize("how", ["sigint", "sigterm"])
def test_recorder_counts_and_two_independent_readers_agree(tmp_path, how):
    dom = new_domain()
    rec, bag = _start_recorder(tmp_path, dom)
    try:
        with probe_node(dom) as (node, ex):
            sent = _publish_all(node, ex, rec)
            time.sleep(1.0)
    finally:
        if how == "sigterm":
            rec.p.send_signal(signal.SIGTERM)
            rec.p.wait(15)
        rec.stop()
    assert rec.p.returncode == 0, rec.output()
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    assert counts == {"/t/pose": N, "/t/array": N}
    assert meta["storage_identifier"] == "mcap"
    p1, a1 = _read_rosbags(bag)
    p2, a2 = _read_mcap(bag)
    assert p1 == p2 == [(x, y) for x, y, _ in sent]
    assert a1 == a2 == [a for _, _, a in sent]


def test_kill_9_keeps_everything_flushed(tmp_path):
    dom = new_domain()
    rec, bag = _start_recorder(tmp_path, dom, "flush_period:=0.2")
    try:
        with probe_node(dom) as (node, ex):
            sent = _publish_all(node, ex, rec)
            time.sleep(1.0)  # > flush_period: all of it is on disk
            os.kill(rec.p.pid, signal.SIGKILL)
            rec.p.wait(10)
    finally:
        rec.stop()
    (f,) = list(bag.glob("*.mcap"))
    assert not mcap_is_complete(f)  # killed: no summary, no footer, no end magic
    assert repair_mcap(f) == 0  # whole chunks only were on disk: no torn record to drop
    p1, a1 = _read_rosbags(bag)
    p2, a2 = _read_mcap(bag)
    assert p1 == p2 == [(x, y) for x, y, _ in sent]
    assert a1 == a2 and len(a1) == N


def _chunks(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, end, message_end_time) of every whole Chunk record, by reading the MCAP record
    framing directly (magic; opcode u8, length u64, body; a Chunk body starts with its
    message_start_time u64 and message_end_time u64)."""
    import struct

    out, pos = [], 8
    while pos + 9 <= len(data):
        op, n = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if pos + 9 + n > len(data):
            break
        if op == 0x06:
            out.append((pos, pos + 9 + n, struct.unpack_from("<Q", data, pos + 17)[0]))
        pos += 9 + n
    return out


def _log_times(bag):
    from mcap.reader import make_reader

    (f,) = list(bag.glob("*.mcap"))
    with open(f, "rb") as fh:
        return [m.log_time for _, _, m in make_reader(fh).iter_messages()]


def test_kill_9_while_publishing_loses_at_most_a_flush_period(tmp_path):
    period = 0.2
    dom = new_domain()
    rec, bag = _start_recorder(tmp_path, dom, f"flush_period:={period}")
    sent_at: list[float] = []
    try:
        with probe_node(dom) as (node, ex):
            pub = node.create_publisher(PoseStamped, "/t/pose", ros_io.LOCKSTEP_QOS)
            assert spin_until(ex, lambda: pub.get_subscription_count() > 0, 30), rec.output()
            t0 = time.monotonic()
            while time.monotonic() - t0 < 2.0:  # ~500 msgs/s, still publishing at the kill
                m = PoseStamped()
                m.header.frame_id = "map"
                m.pose.position.x = float(len(sent_at))
                pub.publish(m)
                sent_at.append(time.monotonic())
                time.sleep(0.002)
            killed_at, killed_wall = time.monotonic(), time.time()
            os.kill(rec.p.pid, signal.SIGKILL)
            rec.p.wait(10)
            for _ in range(20):
                m.pose.position.x = -1.0  # after the kill: must not be in the bag
                pub.publish(m)
    finally:
        rec.stop()
    (f,) = list(bag.glob("*.mcap"))
    raw = f.read_bytes()
    repair_mcap(f)
    got = [x for x, _ in _read_rosbags(bag)[0]]
    times_full = _log_times(bag)
    assert got == [float(i) for i in range(len(got))]  # in order, none missing, none after
    # what the recorder had received by its last flush is on disk: the newest message there
    # was received (its log time) within a flush period of the kill, plus 0.3 s for a flush
    # timer that runs late on a busy machine. Judged on the recorder's own receive times, not
    # the sender's: a message still in transport at the kill is lost with any recorder
    assert len(got) > 300, (len(got), len(sent_at))
    assert max(times_full) * 1e-9 >= killed_wall - period - 0.3, (
        killed_wall - max(times_full) * 1e-9
    )
    assert sum(t < killed_at - 1.0 for t in sent_at) <= len(got)  # a second late: none lost

    # a crash in the middle of writing a chunk: cut the killed file inside its last whole
    # chunk; the repair drops that torn record and keeps every whole chunk before it
    chunks = _chunks(raw)
    assert len(chunks) >= 3, chunks  # flushed several times while publishing
    start, end, _ = chunks[-1]
    keep_until = chunks[-2][2]
    f.write_bytes(raw[: (start + end) // 2])
    assert repair_mcap(f) == (start + end) // 2 - start  # exactly the torn chunk dropped
    times = _log_times(bag)
    assert times and max(times) <= keep_until
    got2 = [x for x, _ in _read_rosbags(bag)[0]]
    assert got2 == got[: len(got2)] and len(got2) == len(times)
    assert len(got2) == sum(t <= keep_until for t in times_full)


def test_sqlite3_storage_option(tmp_path):
    dom = new_domain()
    rec, bag = _start_recorder(tmp_path, dom, "storage:=sqlite3")
    try:
        with probe_node(dom) as (node, ex):
            sent = _publish_all(node, ex, rec, n=40)
            time.sleep(1.0)
    finally:
        rec.stop()
    assert list(bag.glob("*.db3"))
    p1, _ = _read_rosbags(bag)
    assert p1 == [(x, y) for x, y, _ in sent]


def _write_bag(path, with_run=True, truncate=False):
    """A bag written by rosbags' own writer, not by our recorder."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    F = ts.types["std_msgs/msg/Float64MultiArray"]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    PoseS = ts.types["geometry_msgs/msg/PoseStamped"]
    Header = ts.types["std_msgs/msg/Header"]
    Stamp = ts.types["builtin_interfaces/msg/Time"]
    P = ts.types["geometry_msgs/msg/Pose"]
    Pt = ts.types["geometry_msgs/msg/Point"]
    Qn = ts.types["geometry_msgs/msg/Quaternion"]
    Tw = ts.types["geometry_msgs/msg/TwistStamped"]
    Twist = ts.types["geometry_msgs/msg/Twist"]
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        other = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(
            other,
            1,
            ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"),
        )
        if not with_run:
            return
        tr = w.add_connection(
            "/tdavq_planner/trial", "std_msgs/msg/Float64MultiArray", typestore=ts
        )
        sn = w.add_connection(
            "/tdavq_planner/snapshot", "std_msgs/msg/Float64MultiArray", typestore=ts
        )
        po = w.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        cv = w.add_connection("/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=ts)
        mp = w.add_connection("/map", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        grid = ts.types["nav_msgs/msg/OccupancyGrid"](
            header=Header(stamp=Stamp(sec=1, nanosec=0), frame_id="map"),
            info=ts.types["nav_msgs/msg/MapMetaData"](
                map_load_time=Stamp(sec=1, nanosec=0),
                resolution=0.25,
                width=6,
                height=4,
                origin=P(
                    position=Pt(x=-0.5, y=-0.5, z=0.0), orientation=Qn(x=0.0, y=0.0, z=0.0, w=1.0)
                ),
            ),
            data=np.array([100] * 6 + [0] * 12 + [100] * 6, dtype=np.int8),  # bottom, top walls
        )
        w.write(mp, 10**9, ts.serialize_cdr(grid, "nav_msgs/msg/OccupancyGrid"))
        t = 10**9
        for k in range(1, 121):
            for s in range(5):
                t += 10**7
                hdr = Header(stamp=Stamp(sec=t // 10**9, nanosec=t % 10**9), frame_id="map")
                pose = P(
                    position=Pt(x=0.5 * s, y=0.5 * (k % 3), z=0.0),
                    orientation=Qn(x=0.0, y=0.0, z=0.0, w=1.0),
                )
                w.write(
                    po,
                    t,
                    ts.serialize_cdr(PoseS(header=hdr, pose=pose), "geometry_msgs/msg/PoseStamped"),
                )
                tw = Tw(
                    header=hdr,
                    twist=Twist(linear=V3(x=1.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)),
                )
                w.write(cv, t + 10**6, ts.serialize_cdr(tw, "geometry_msgs/msg/TwistStamped"))
            row = [k, 5.0, 1.0, float(k > 20), 7.0, 0.1]
            lay = Layout(
                dim=[Dim(label="trial,steps,return,success,cells,epsilon", size=6, stride=6)],
                data_offset=0,
            )
            w.write(
                tr,
                t + 2 * 10**6,
                ts.serialize_cdr(
                    F(layout=lay, data=np.array(row)), "std_msgs/msg/Float64MultiArray"
                ),
            )
        cw = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
        q = np.array([[0.1, 0.2, 0.0, 0.0], [0.0, 0.0, 0.3, 0.0], [0.0, 0.5, 0.0, 0.1]])
        rows = np.hstack([cw, q])
        lay = Layout(
            dim=[
                Dim(label="cells", size=3, stride=18),
                Dim(label="columns:dim=2;scale=0.5,0.5", size=6, stride=6),
            ],
            data_offset=0,
        )
        w.write(
            sn,
            t + 5 * 10**6,
            ts.serialize_cdr(F(layout=lay, data=rows.ravel()), "std_msgs/msg/Float64MultiArray"),
        )


def test_analyze_a_bag_written_by_rosbags_not_by_our_recorder(tmp_path):
    bag = tmp_path / "foreign"
    _write_bag(bag)
    out = analyze(bag, tmp_path / "an")
    for fig in ("learning", "success", "cells", "partition", "tick_period", "latency"):
        assert (out / f"{fig}.png").stat().st_size > 1000, fig
    summary = (out / "summary.md").read_text()
    assert "trials: 120" in summary and "success over the last 100 trials: 100%" in summary
    assert "3 codewords" in summary and "tick period: p50 10.000 ms" in summary
    figs = sorted(p.stem for p in out.glob("*.png"))
    assert summary.endswith("## Figures\n\n" + "\n".join(f"![{f}]({f}.png)" for f in figs) + "\n")
    from tdavq_ros.bags.analysis import read_bag

    occ, x0, y0, res = read_bag(bag).occupancy  # the world recorded from the sim's map topic
    assert occ.shape == (4, 6) and (x0, y0, res) == (-0.5, -0.5, 0.25)
    assert occ[0].all() and occ[3].all() and not occ[1:3].any()


def test_analyze_clear_errors(tmp_path):
    bag = tmp_path / "chatter"
    _write_bag(bag, with_run=False)
    with pytest.raises(BagError, match=r"none of the expected topics.*/chatter"):
        analyze(bag, tmp_path / "x")
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        analyze(tmp_path, tmp_path / "y")
    good = tmp_path / "cut"
    _write_bag(good)
    (f,) = list(good.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) // 3])
    # cut short inside its only chunk: terminated in place, and nothing of the run is left
    with pytest.raises(BagError, match="none of their messages could be read"):
        analyze(good, tmp_path / "z")
    f.write_bytes(b"garbage" * 100)  # not MCAP at all
    with pytest.raises(BagError, match="not an MCAP file"):
        analyze(good, tmp_path / "w")
    import subprocess

    from rostest_util import BIN

    r = subprocess.run(
        [str(BIN / "tdavq"), "analyze", str(tmp_path)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "not a rosbag2 bag" in r.stderr and "Traceback" not in r.stderr


def test_snapshot_layout_roundtrip():
    from tdavq_ros.bags.layouts import snapshot_from_msg

    cw = np.array([[0.1, 0.2, 1.0, 2.0, 0.01], [0.3, 0.4, 0.0, 0.0, 0.0]])
    q = np.array([[1.0] * 8, [2.0] * 8])
    m = ros_io.snapshot_msg(cw, q, (0.005, 0.005, 5.0, 5.0, 0.1))
    assert isinstance(m.layout.dim[0], MultiArrayDimension)
    c2, q2, s2 = snapshot_from_msg(m)
    np.testing.assert_array_equal(c2, cw)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_array_equal(s2, [0.005, 0.005, 5.0, 5.0, 0.1])


def test_trial_paths_are_cut_at_each_reset():
    """Three trials of half-unit steps. A trial's summary arrives after its last pose, and the
    robot is put back only after that: each window from one summary to the next opens with
    poses still at the last trial's end, then the reset's jump. Each path is its trial's own
    poses, from its start, with no line across a jump; the last window before any summary (a
    run cut short) is not a trial."""
    from tdavq_ros.bags.analysis import BagData, _trial_paths

    d = BagData()
    t = 0
    starts = [(0.0, 0.0), (9.0, 9.0), (4.0, -3.0)]
    lengths = [5, 4, 6]
    for i, (first, n) in enumerate(zip(starts, lengths)):
        if i:  # still where the last trial ended, until the reset moves it
            for _ in range(2):
                t += 10
                d.poses.append((t, *d.poses[-1][1:]))
        for k in range(n):
            t += 10
            d.poses.append((t, first[0] + 0.5 * k, first[1]))
        d.trials.append((t + 1, [i + 1, n, 0, 0, 1, 0]))
    paths = _trial_paths(d, 3)
    assert [p[0].tolist() for p in paths] == [list(s) for s in starts]
    assert [len(p) for p in paths] == lengths
    for p in paths:
        assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() <= 0.5
    assert [p[0].tolist() for p in _trial_paths(d, 2)] == [list(s) for s in starts[1:]]
    for k in range(3):  # a trial cut short, with no summary
        d.poses.append((t + 10 * (k + 2), 20.0 + 0.5 * k, 0.0))
    assert [len(p) for p in _trial_paths(d, 3)] == lengths


@pytest.fixture
def plot_calls(monkeypatch):
    """The analysis's figures, recorded instead of drawn: {file stem: (args, kwargs)}."""
    from tdavq_ros import plots

    calls = {}

    def record(name):
        def fake(*args, **kwargs):
            path = next(a for a in args if isinstance(a, os.PathLike))
            calls[path.stem] = (name, args, kwargs)

        return fake

    for name in ("curves", "histogram", "partition_arrays", "trajectory"):
        monkeypatch.setattr(plots, name, record(name))
    return calls


def _hand_bag(path, trials, poses, cmds, decisions, decoy_trials=(), snapshots=()):
    """A bag from lists: trials [(t_ns, row)], poses [(t_ns, x, y)], cmds [(t_ns, stamp_ns)],
    decisions [(t_ns, rows)], decoy ~/trial messages with another layout [(t_ns, data)] and
    snapshots [(t_ns, codewords, q, scale)]."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    F, Lay, Dim = (T[f"std_msgs/msg/{n}"] for n in ("Float64MultiArray", "MultiArrayLayout",
                                                     "MultiArrayDimension"))  # fmt: skip
    Hdr, Stamp = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    G = {n: T[f"geometry_msgs/msg/{n}"] for n in ("PoseStamped", "Pose", "Point", "Quaternion",
                                                  "TwistStamped", "Twist", "Vector3")}  # fmt: skip

    def hdr(ns):
        return Hdr(stamp=Stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="map")

    def table(dims, data):
        lay = Lay(dim=[Dim(label=lb, size=n, stride=n) for lb, n in dims], data_offset=0)
        return F(layout=lay, data=np.asarray(data, dtype=float).ravel())

    msgs = []  # (t, topic, type, message)
    fa = "std_msgs/msg/Float64MultiArray"
    for t, row in trials:
        msgs.append((t, "/ns/tdavq_planner/trial", fa, table([(TRIAL_FIELDS, 6)], row)))
    for t, data in decoy_trials:
        msgs.append((t, "/ns/tdavq_planner/trial", fa, table([("something,else", 6)], data)))
    for t, rows in decisions:
        msgs.append((t, "/ns/tdavq_planner/decision", fa,
                     table([("rows", len(rows)), (DECISION_FIELDS_6, 6)], rows)))  # fmt: skip
    for t, x, y in poses:
        pose = G["Pose"](position=G["Point"](x=x, y=y, z=0.0),
                         orientation=G["Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))  # fmt: skip
        msgs.append((t, "/ns/pose", "geometry_msgs/msg/PoseStamped",
                     G["PoseStamped"](header=hdr(t), pose=pose)))  # fmt: skip
    for t, cw, q, scale in snapshots:
        label = f"columns:dim={cw.shape[1]};scale=" + ",".join(map(str, scale))
        msgs.append((t, "/ns/tdavq_planner/snapshot", fa,
                     table([("cells", len(cw)), (label, cw.shape[1] + q.shape[1])],
                           np.hstack([cw, q]))))  # fmt: skip
    zero = G["Vector3"](x=0.0, y=0.0, z=0.0)
    for t, stamp in cmds:
        tw = G["TwistStamped"](header=hdr(stamp), twist=G["Twist"](linear=zero, angular=zero))
        msgs.append((t, "/ns/cmd_vel", "geometry_msgs/msg/TwistStamped", tw))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for t, topic, typ, m in sorted(msgs, key=lambda r: r[0]):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(m, typ))


def test_the_summary_is_what_a_hand_computation_of_the_bag_gives(tmp_path, plot_calls):
    """Every number of summary.md and every figure's data, recomputed here from the lists the
    bag was written from."""
    rng = np.random.default_rng(3)
    n_trials = 130
    steps = rng.integers(3, 60, n_trials).astype(float)
    success = (rng.random(n_trials) < np.linspace(0.1, 0.8, n_trials)).astype(float)
    cells = np.minimum(np.arange(n_trials) // 4 + 5, 30).astype(float)
    cells[-1] = 22.0  # merged at the end: the last differs from the max
    trials = [(10**9 * (k + 1), [k + 1, steps[k], 1.0, success[k], cells[k], 0.1])
              for k in range(n_trials)]  # fmt: skip
    decoys = [(10**9 * (k + 1) + 5, [99.0] * 6) for k in range(0, n_trials, 10)]
    stamps = np.cumsum(rng.integers(5 * 10**6, 40 * 10**6, 400))  # distinct periods (ns)
    stamps = np.insert(stamps, 50, stamps[49])  # a repeated stamp: no period of zero
    recv = stamps + rng.integers(0, 3 * 10**6, len(stamps))
    recv = np.maximum.accumulate(recv)
    pose_t = np.sort(rng.integers(0, int(recv[-1]), 300))
    poses = [(int(t), 0.5 * i, 0.0) for i, t in enumerate(pose_t)]
    # 41 moves in 0.82 s: outcomes reached 21, blocked 13, timed out 7; distinct durations
    outcome = [0, 0, 1, 2, 0, 1]
    dec = [[0.02 * i, 0.02 * i + 0.001 * (1 + (7 * i) % 41), i % 4, outcome[i % 6], 1.0, 1]
           for i in range(41)]  # fmt: skip
    counts = [sum(outcome[i % 6] == k for i in range(41)) for k in (0, 1, 2)]
    _hand_bag(tmp_path / "bag", trials, poses, list(zip(recv.tolist(), stamps.tolist())),
              [(5, dec[:20]), (6, dec[20:])], decoys)  # fmt: skip
    text = (analyze(tmp_path / "bag", tmp_path / "out") / "summary.md").read_text()

    last = success[-100:]
    ok = [s for s, w in zip(steps[-100:], last) if w]
    per = [(b - a) / 1e6 for a, b in itertools.pairwise(stamps) if b > a]
    lat = []
    for t in recv:  # the newest pose received at or before each command
        before = [p for p in pose_t if p <= t]
        if before:
            lat.append((t - before[-1]) / 1e6)
    avg = sum(success[-100:]) / 100
    dur = [1e3 * (r[1] - r[0]) for r in dec]
    expected = [
        f"- trials: {n_trials} (trial 1 to {n_trials})",
        f"- success over the last 100 trials: {100 * last.mean():.0f}%",
        f"- median steps of the last successful trials: {np.median(ok):.0f}",
        "- cells at the end: 22 (max 30)",
        f"- final moving-average success (100): {100 * avg:.0f}%",
        f"- tick period: p50 {np.percentile(per, 50):.3f} ms, p99 {np.percentile(per, 99):.3f} "
        f"ms ({len(per)} ticks)",
        f"- observation-to-command latency: p50 {np.percentile(lat, 50):.3f} ms, p99 "
        f"{np.percentile(lat, 99):.3f} ms",
        f"- decisions (moves): 41: reached {100 * counts[0] / 41:.0f} %, blocked "
        f"{100 * counts[1] / 41:.0f} %, timed out {100 * counts[2] / 41:.0f} %; move time p50 "
        f"{np.median(dur):.1f} ms, "
        f"{40 / (dec[-1][1] - dec[0][1]):.1f} decisions/s",
    ]
    for line in expected:
        assert line in text, (line, text)
    assert "\n\nNot in the bag (figures skipped): ~/snapshot (codebook).\n" in text
    assert "| /ns/pose | 300 |" in text and f"| /ns/cmd_vel | {len(stamps)} |" in text
    figs = {k: (name, args[0]) for k, (name, args, _) in plot_calls.items()}
    assert sorted(figs) == ["cells", "latency", "learning", "move_time", "success", "tick_period",
                            "trajectory"]  # fmt: skip
    want_xy = np.array([(x, y) for _, x, y in poses])
    assert figs["trajectory"][0] == "trajectory"
    np.testing.assert_array_equal(figs["trajectory"][1], want_xy)  # every pose, in order
    for stem, want in (("tick_period", per), ("latency", lat), ("move_time", dur)):
        assert figs[stem][0] == "histogram"
        np.testing.assert_allclose(figs[stem][1], want, rtol=1e-12, err_msg=stem)
    for stem, want in (("learning", steps), ("success", success), ("cells", cells)):
        assert figs[stem][0] == "curves" and list(figs[stem][1]) == ["run"]
        np.testing.assert_array_equal(figs[stem][1]["run"][0], want, err_msg=stem)
    titles = {k: args[2:4] for k, (_, args, _) in plot_calls.items()}
    assert titles == {
        "learning": ("Steps per trial", "steps (20-trial mean)"),
        "success": ("Success rate", "success over 100 trials"),
        "cells": ("Cells per trial", "cells"),
        "tick_period": ("Control tick period (cmd_vel stamps)", "period (ms)"),
        "latency": ("Observation-to-command latency (receive times)", "latency (ms)"),
        "move_time": ("Time per decision (one move)", "move time (ms)"),
        "trajectory": ("Where the robot went", None),  # no map in this bag
    }
    assert plot_calls["learning"][2]["window"] == 20 and plot_calls["learning"][2]["logy"]
    assert plot_calls["success"][2] == {"window": 100, "hline": 0.9, "hline_label": "90 %"}


@pytest.mark.parametrize("n_actions", [4, 8])
def test_the_partition_figure_gets_the_snapshot_and_the_last_three_trials(
    tmp_path, plot_calls, n_actions
):
    """The last snapshot (not the first) is drawn in its own scale with the compass of its
    action count, and the poses of the last three trials as paths, cut at the resets."""
    from tdavq_ros.training.tasks import COMPASS, EIGHT

    trials, poses, t = [], [], 0
    for k in range(5):  # trial k+1 starts at (k, 10 k) and walks 3 half-steps in x
        for s in range(4):
            t += 10**7
            poses.append((t, k + 0.5 * s, 10.0 * k))
        trials.append((t + 1, [k + 1, 4, 1.0, 1.0, 3, 0.1]))
    rng = np.random.default_rng(1)
    first = (5, rng.random((2, 2)), rng.random((2, n_actions)), (1.0, 1.0))
    cw, q = rng.random((3, 2)), rng.random((3, n_actions))
    last = (t + 2, cw, q, (0.25, 0.5))
    _hand_bag(tmp_path / "b", trials, poses, [], [], snapshots=[first, last])
    text = (analyze(tmp_path / "b", tmp_path / "o") / "summary.md").read_text()
    assert f"- last codebook snapshot: 3 codewords, {n_actions} actions" in text
    name, args, kwargs = plot_calls["partition"]
    assert args[6] == "Partition from the last snapshot" and kwargs["occupancy"] is None
    got_cw, got_q, scale, dirs, unit = args[:5]
    np.testing.assert_array_equal(got_cw, cw)
    np.testing.assert_array_equal(got_q, q)
    assert list(scale) == [0.25, 0.5] and unit == 0.25
    assert dirs is (COMPASS if n_actions == 4 else EIGHT)
    paths = args[7]
    assert [p[0].tolist() for p in paths] == [[2.0, 20.0], [3.0, 30.0], [4.0, 40.0]]
    assert all(len(p) == 4 for p in paths)


def test_table_and_snapshot_layouts_are_read_only_when_they_are_ours():
    from tdavq_ros.bags.layouts import snapshot_from_msg, table_rows

    def msg(dims, data):
        return Float64MultiArray(
            layout=MultiArrayLayout(
                dim=[MultiArrayDimension(label=lb, size=n, stride=n) for lb, n in dims]
            ),
            data=[float(v) for v in data],
        )

    rows = [[1.0, 2.0, 3.0, 0.0, 1.0, 4.0], [5.0, 6.0, 7.0, 1.0, 0.5, 4.0]]
    good = msg([("rows", 2), (DECISION_FIELDS, 6)], np.ravel(rows))
    assert table_rows(good, DECISION_FIELDS) == rows
    assert table_rows(good, TRIAL_FIELDS) == []  # another table
    assert table_rows(msg([(DECISION_FIELDS, 6)], rows[0]), DECISION_FIELDS) == []  # 1 dim
    old = msg([("cells", 2), ("columns:dim=1", 3)], [0.5, 1.0, 2.0, 0.7, 3.0, 4.0])
    cw, q, scale = snapshot_from_msg(old)  # written before snapshots carried their scale
    assert cw.tolist() == [[0.5], [0.7]] and q.tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert scale.tolist() == [1.0]


def test_read_bag_edges_name_the_problem_and_read_what_is_there(tmp_path, plot_calls, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tdavq_ros.bags.analysis import read_bag

    with pytest.raises(BagError) as e:
        read_bag(tmp_path / "nope")
    assert str(e.value) == f"{tmp_path / 'nope'}: no such file or directory"
    with Writer(tmp_path / "empty", version=9, storage_plugin=StoragePlugin.MCAP):
        pass
    with pytest.raises(BagError) as e:
        read_bag(tmp_path / "empty")
    assert str(e.value).endswith("are in the bag; it has: none")
    # only poses, then only commands: each is a run worth analysing
    _hand_bag(tmp_path / "p", [], [(10, 0.0, 0.0), (20, 0.5, 0.0)], [], [])
    text = (analyze(tmp_path / "p") / "summary.md").read_text()
    assert (tmp_path / "p_analysis" / "summary.md").exists()  # beside the bag by default
    assert text.startswith(f"# Analysis of `{tmp_path / 'p'}`\n\n| topic | messages |\n|---|---|\n")
    assert "Not in the bag (figures skipped): ~/trial (per-trial summaries), ~/snapshot " \
           "(codebook), cmd_vel." in text  # fmt: skip
    _hand_bag(tmp_path / "c", [], [], [(10, 10), (20, 20), (30, 30)], [])
    deep = tmp_path / "x" / "y" / "z"
    analyze(tmp_path / "c", deep)
    text = (analyze(tmp_path / "c", deep) / "summary.md").read_text()  # again, same folder
    assert (deep / "summary.md").read_text() == text and not (tmp_path / "c_analysis").exists()
    assert "| /ns/cmd_vel | 3 |\n\n- cmd_vel from /ns/cmd_vel (geometry_msgs/msg/TwistStamped), " \
           "by its name (cmd_vel)\n- tick period" in text  # fmt: skip
    assert "- tick period: p50 0.000 ms" in text and text.endswith(", pose.\n\n## Figures\n\n")
    # three command stamps give two periods: enough; a period under 1 ms still counts
    assert plot_calls["tick_period"][1][0].tolist() == pytest.approx([1e-5, 1e-5])
    _hand_bag(tmp_path / "c2", [], [], [(10, 10), (20, 20)], [])
    plot_calls.clear()
    analyze(tmp_path / "c2")
    assert "tick_period" not in plot_calls
    good = tmp_path / "cut"
    _write_bag(good)
    (f,) = list(good.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[:-40])  # the end cut off: repaired in place, with a note
    capsys.readouterr()
    read_bag(good)
    assert f"note: {f.name} had no end (recorder killed?); terminated it in place" in (
        capsys.readouterr().err
    )


def test_plain_twist_commands_and_the_occupancy_threshold(tmp_path):
    """cmd_vel as an unstamped Twist is counted (no tick period); a map cell is occupied from
    50 % up (nav_msgs' convention), unknown (-1) is free."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from tdavq_ros.bags.analysis import read_bag

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cv = w.add_connection("/robot/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
        mp = w.add_connection("/map", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        for t in (5, 7):
            w.write(cv, t, ts.serialize_cdr(T["geometry_msgs/msg/Twist"](linear=v, angular=v),
                                            "geometry_msgs/msg/Twist"))  # fmt: skip
        stamp = T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
        origin = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )
        grid = T["nav_msgs/msg/OccupancyGrid"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"),
            info=T["nav_msgs/msg/MapMetaData"](
                map_load_time=stamp, resolution=0.5, width=4, height=1, origin=origin
            ),
            data=np.array([49, 50, 51, -1], dtype=np.int8),
        )
        w.write(mp, 1, ts.serialize_cdr(grid, "nav_msgs/msg/OccupancyGrid"))
    d = read_bag(tmp_path / "b")
    assert d.cmd_recv == [5, 7] and d.cmd_stamps == []
    occ, x0, y0, res = d.occupancy
    assert occ.tolist() == [[False, True, True, False]] and (x0, y0, res) == (1.0, 2.0, 0.5)


def test_trial_path_edges():
    """A run with no summary is one path; a jump is a cut when longer than 3 median steps;
    a pose received at a summary's own time belongs to the trial that summary ends; a trial
    of one pose, or a trial left with one pose after its reset, has no path (and the trials
    after it still do)."""
    from tdavq_ros.bags.analysis import BagData, _trial_paths

    d = BagData(poses=[(10 * k, 0.5 * k, 0.0) for k in range(5)])
    assert [len(p) for p in _trial_paths(d, 3)] == [5]
    d = BagData(poses=[(10, 0.0, 0.0), (20, 0.5, 0.0), (30, 1.0, 0.0), (40, 2.75, 0.0),
                       (50, 3.25, 0.0), (60, 4.75, 0.0)])  # fmt: skip
    # steps 0.5, 0.5, 1.75, 0.5, 1.5: median 0.5, so 1.75 is a cut and 1.5 (exactly 3x) is not
    d.trials = [(60, [1, 6, 0, 0, 1, 0])]
    (p,) = _trial_paths(d, 3)
    assert p[:, 0].tolist() == [2.75, 3.25, 4.75]
    d = BagData(poses=[(10, 0.0, 0.0), (20, 0.5, 0.0), (30, 1.0, 0.0),  # trial 1, ends at 30
                       (40, 9.0, 9.0),  # trial 2: one pose
                       (50, 9.0, 9.0), (60, 30.0, 0.0),  # trial 3: one pose after its reset
                       (70, 30.0, 0.0), (80, 20.0, 0.0), (90, 20.5, 0.0),
                       (100, 21.0, 0.0)])  # fmt: skip
    d.trials = [(30, [1] * 6), (40, [2] * 6), (60, [3] * 6), (100, [4] * 6)]
    paths = _trial_paths(d, 4)
    assert [p[0].tolist() for p in paths] == [[0.0, 0.0], [20.0, 0.0]]
    assert [len(p) for p in paths] == [3, 3]


def test_trial_paths_without_a_reset_jump_and_of_two_poses():
    """Reset-free: each trial goes on from where the last ended, so only the summaries' times
    cut; a pose received at the summary's time is the ending trial's, not the next one's, and
    two poses make a path."""
    from tdavq_ros.bags.analysis import BagData, _trial_paths

    d = BagData(poses=[(10, 0.0, 0.0), (20, 0.5, 0.0), (30, 1.0, 0.0), (40, 1.5, 0.0),
                       (50, 2.0, 0.0), (60, 2.5, 0.0)])  # fmt: skip
    d.trials = [(30, [1] * 6), (50, [2] * 6), (60, [3] * 6)]
    paths = _trial_paths(d, 3)
    assert [p[:, 0].tolist() for p in paths] == [[0.0, 0.5, 1.0], [1.5, 2.0]]


def test_decisions_of_the_current_layout_add_turns_obstacles_and_time_turning(tmp_path, plot_calls):
    """Seven columns (turn_time last); outcomes 3 (turn blocked) and 4 (obstacle) are shared
    out only when there are any; the time turning is the turns' sum over the moves' time."""
    from tdavq_ros.bags.analysis import _decisions
    from tdavq_ros.bags.layouts import decision_rows

    rows = [[0.0, 2.0, 0, 0, 1.0, 1, 0.5], [2.0, 3.0, 1, 3, 0.0, 1, 1.0],
            [3.0, 4.0, 2, 4, 0.0, 1, 0.0], [4.0, 5.0, 3, 0, 1.0, 1, 0.0]]  # fmt: skip
    line = _decisions(rows, tmp_path)
    assert line == (
        "- decisions (moves): 4: reached 50 %, blocked 0 %, timed out 0 %, turn blocked 25 %, "
        "obstacle 25 %; turning in place 30 % of the move time; move time p50 1000.0 ms, "
        "1.0 decisions/s"  # 3 decisions over the 3 s between the first and last ends
    )
    old = Float64MultiArray(
        layout=MultiArrayLayout(dim=[MultiArrayDimension(label="rows", size=1, stride=6),
                                     MultiArrayDimension(label=DECISION_FIELDS_6, size=6,
                                                         stride=6)]),
        data=[0.0, 1.0, 2.0, 1.0, 0.5, 3.0],
    )  # fmt: skip
    assert decision_rows(old) == [[0.0, 1.0, 2.0, 1.0, 0.5, 3.0, 0.0]]  # an old bag: no turns


def test_one_decision_has_no_rate(tmp_path, plot_calls):
    from tdavq_ros.bags.analysis import _decisions

    line = _decisions([[1.0, 1.25, 0, 1, 0.2, 1]], tmp_path)
    assert line == (
        "- decisions (moves): 1: reached 0 %, blocked 100 %, timed out 0 %; move time p50 250.0 ms"
    )


def test_latency_is_from_the_newest_pose_at_or_before_each_command():
    from tdavq_ros.bags.analysis import BagData, _latencies

    d = BagData(poses=[(100, 0.0, 0.0), (200, 0.0, 0.0)], cmd_recv=[50, 100, 150, 200, 260])
    # 50: before any pose (left out); 100 and 200: at a pose's own time (0, kept)
    assert _latencies(d).tolist() == pytest.approx([0.0, 50e-9, 0.0, 60e-9])


def test_failing_runs_foreign_topics_and_unreadable_bags_are_said_as_such(tmp_path, plot_calls):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from tdavq_ros.bags.analysis import read_bag

    # trials only, none a success: analysed, and it says so
    _hand_bag(
        tmp_path / "t", [(10 * k, [k, 50, 0.0, 0.0, 4, 1.0]) for k in range(1, 6)], [], [], []
    )
    text = (analyze(tmp_path / "t", tmp_path / "to") / "summary.md").read_text()
    assert "- success over the last 5 trials: 0%\n- no success yet\n" in text
    # the map recorded from the sim goes with the partition figure
    _write_bag(tmp_path / "m")
    analyze(tmp_path / "m", tmp_path / "mo")
    occ = plot_calls["partition"][2]["occupancy"]
    assert occ[0].shape == (4, 6) and occ[1:] == (-0.5, -0.5, 0.25)
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Writer(tmp_path / "f", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for topic in ("/chatter", "/other"):
            c = w.add_connection(topic, "std_msgs/msg/String", typestore=ts)
            w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="x"),
                                           "std_msgs/msg/String"))  # fmt: skip
    with pytest.raises(BagError) as e:
        read_bag(tmp_path / "f")
    assert str(e.value).endswith("are in the bag; it has: /chatter, /other")
    with Writer(tmp_path / "e", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection("/a/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        w.add_connection("/a/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=ts)
    with pytest.raises(BagError) as e:
        read_bag(tmp_path / "e")
    assert str(e.value) == (
        f"{tmp_path / 'e'}: it lists /a/cmd_vel, /a/pose but none of their messages could be "
        "read (truncated bag?)"
    )
    (tmp_path / "e" / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    with pytest.raises(BagError) as e:
        read_bag(tmp_path / "e")
    assert str(e.value).startswith(f"{tmp_path / 'e'}: unreadable (truncated or corrupt?): ")


def _robot_bag(path, kind: str, pose_topic: str, cmd_topic: str, extra_pose: str = "",
               diagnostics: dict | None = None, others: dict | None = None) -> None:  # fmt: skip
    """A bag as ``ros2 bag record`` on a robot writes it (rosbags' writer, not the project's
    recorder): the pose as ``kind`` (pose, odometry, covariance) on ``pose_topic``, the
    commands as plain Twist on ``cmd_topic``, the planner's ~/trial rows; optionally a second
    pose topic, ``others`` (topic -> (kind, one message every this many poses, each just
    before the pose, so their connections come first), at (7, 7)) and
    the planner's /diagnostics naming its topics."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    g = {n: T[f"geometry_msgs/msg/{n}"] for n in (
        "PoseStamped", "Pose", "Point", "Quaternion", "Twist", "Vector3", "PoseWithCovariance",
        "PoseWithCovarianceStamped", "TwistWithCovariance")}  # fmt: skip
    Hdr, Stamp = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    F, Lay, Dim = (T[f"std_msgs/msg/{n}"] for n in ("Float64MultiArray", "MultiArrayLayout",
                                                     "MultiArrayDimension"))  # fmt: skip
    D = {n: T[f"diagnostic_msgs/msg/{n}"] for n in ("DiagnosticArray", "DiagnosticStatus",
                                                    "KeyValue")}  # fmt: skip

    def hdr(ns):
        return Hdr(stamp=Stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="odom")

    def pose_msg(ns, x, y, as_kind):
        p = g["Pose"](position=g["Point"](x=x, y=y, z=0.0),
                      orientation=g["Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))  # fmt: skip
        cov = g["PoseWithCovariance"](pose=p, covariance=np.zeros(36))
        if as_kind == "pose":
            return "geometry_msgs/msg/PoseStamped", g["PoseStamped"](header=hdr(ns), pose=p)
        if as_kind == "covariance":
            return ("geometry_msgs/msg/PoseWithCovarianceStamped",
                    g["PoseWithCovarianceStamped"](header=hdr(ns), pose=cov))  # fmt: skip
        zero = g["Vector3"](x=0.0, y=0.0, z=0.0)
        tw = g["TwistWithCovariance"](twist=g["Twist"](linear=zero, angular=zero),
                                      covariance=np.zeros(36))  # fmt: skip
        return "nav_msgs/msg/Odometry", T["nav_msgs/msg/Odometry"](
            header=hdr(ns), child_frame_id="base_link", pose=cov, twist=tw
        )

    msgs = []
    for k in range(200):
        ns = 10**9 + k * 20_000_000  # 50 Hz
        typ, m = pose_msg(ns, 0.01 * k, 0.5 * math.sin(k / 30), kind)
        msgs.append((ns, pose_topic, typ, m))
        if extra_pose:
            typ, m = pose_msg(ns + 1000, 9.0, 9.0, "pose")
            msgs.append((ns + 1000, extra_pose, typ, m))
        for j, (topic, (as_kind, every)) in enumerate((others or {}).items()):
            if k % every == 0:  # just before the pose: its connection comes first in the bag
                typ, m = pose_msg(ns - 1500 + j, 7.0, 7.0, as_kind)
                msgs.append((ns - 1500 + j, topic, typ, m))
        tw = g["Twist"](linear=g["Vector3"](x=0.2, y=0.0, z=0.0),
                        angular=g["Vector3"](x=0.0, y=0.0, z=0.1))  # fmt: skip
        msgs.append((ns + 2_000_000, cmd_topic, "geometry_msgs/msg/Twist", tw))
    for k in range(1, 11):
        lay = Lay(dim=[Dim(label=TRIAL_FIELDS, size=6, stride=6)], data_offset=0)
        row = np.array([k, 10.0 + k, 1.0, float(k % 2), 5.0, 0.1])
        msgs.append((10**9 + k * 400_000_000, "/tdavq_planner/trial",
                     "std_msgs/msg/Float64MultiArray", F(layout=lay, data=row)))  # fmt: skip
    if diagnostics:
        kvs = [D["KeyValue"](key=f"topic_{k}", value=v) for k, v in diagnostics.items()]
        st = D["DiagnosticStatus"](level=0, name="tdavq_planner: inputs", message="ok",
                                   hardware_id="tdavq", values=kvs)  # fmt: skip
        arr = D["DiagnosticArray"](header=hdr(10**9), status=[st])
        msgs.append((10**9 + 5, "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", arr))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for t, topic, typ, m in sorted(msgs, key=lambda r: r[0]):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(m, typ))


def _same(a, b) -> bool:
    """Equal figure data: dicts and lists item by item, arrays within float rounding."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def _summary_body(text: str) -> list[str]:
    """The summary's lines past its topic table and sources (what the data says)."""
    return [ln for ln in text.splitlines() if ln.startswith("- ") and " from " not in ln]


@pytest.mark.parametrize("kind", ["odometry", "covariance"])
def test_a_bag_recorded_on_a_turtlebot_gives_the_same_figures_as_the_projects_own(
    tmp_path, plot_calls, kind
):
    """/odom as nav_msgs/Odometry (or AMCL's PoseWithCovarianceStamped) and /cmd_vel as plain
    Twist, written with rosbags' writer: the same summary lines and figure data as the same
    run with PoseStamped on `pose`; the summary says where the pose and commands came from."""
    _robot_bag(tmp_path / "tb3", kind, "/odom", "/cmd_vel")
    _robot_bag(tmp_path / "own", "pose", "/pose", "/cmd_vel")
    a = (analyze(tmp_path / "tb3", tmp_path / "a") / "summary.md").read_text()
    fig_a = {k: v[1][0] for k, v in plot_calls.items()}
    plot_calls.clear()
    b = (analyze(tmp_path / "own", tmp_path / "b") / "summary.md").read_text()
    fig_b = {k: v[1][0] for k, v in plot_calls.items()}
    assert _summary_body(a) == _summary_body(b) and len(_summary_body(a)) >= 6
    assert sorted(fig_a) == sorted(fig_b) and "trajectory" in fig_a and "latency" in fig_a
    for k in fig_a:
        assert _same(fig_a[k], fig_b[k]), k
    assert np.allclose(fig_a["trajectory"], fig_b["trajectory"])
    typ = "nav_msgs/msg/Odometry" if kind == "odometry" else \
        "geometry_msgs/msg/PoseWithCovarianceStamped"  # fmt: skip
    assert f"- pose from /odom ({typ}), by its name (odom)" in a
    assert "- cmd_vel from /cmd_vel (geometry_msgs/msg/Twist), by its name (cmd_vel)" in a


def test_the_pose_topic_is_the_given_one_else_the_planners_else_named_else_refused(
    tmp_path, plot_calls
):
    """Two pose topics (/base/odom_filtered, and /other at (9, 9)): --pose-topic picks one; a
    topic that is not in the bag is refused naming the pose topics there are; without it, the
    one the planner's /diagnostics named; with nothing to go by, the busiest, said so."""
    said = {"pose": "/base/odom_filtered", "cmd_vel": "/base/cmd"}
    _robot_bag(tmp_path / "two", "odometry", "/base/odom_filtered", "/base/cmd",
               extra_pose="/other", diagnostics=said)  # fmt: skip
    text = (analyze(tmp_path / "two", tmp_path / "o") / "summary.md").read_text()
    assert "- pose from /base/odom_filtered (nav_msgs/msg/Odometry), the topic the planner " \
           "used" in text  # fmt: skip
    assert "- cmd_vel from /base/cmd (geometry_msgs/msg/Twist), the topic the planner used" in text
    assert plot_calls["trajectory"][1][0][:, 0].max() < 5  # not /other's (9, 9)
    text = (analyze(tmp_path / "two", tmp_path / "o2", pose_topic="/other") / "summary.md"
            ).read_text()  # fmt: skip
    assert "- pose from /other (geometry_msgs/msg/PoseStamped), as given" in text
    assert plot_calls["trajectory"][1][0][:, 0].min() == 9.0
    with pytest.raises(BagError) as e:
        analyze(tmp_path / "two", tmp_path / "o3", pose_topic="/amcl_pose")
    assert "--pose-topic /amcl_pose: no such topic" in str(e.value)
    assert "/base/odom_filtered (nav_msgs/msg/Odometry)" in str(e.value)
    _robot_bag(tmp_path / "mute", "odometry", "/a/b", "/c/d", extra_pose="/e")
    text = (analyze(tmp_path / "mute", tmp_path / "o4") / "summary.md").read_text()
    assert "the busiest of 2" in text
    assert "- cmd_vel from /c/d (geometry_msgs/msg/Twist), the only one of its types" in text


def test_the_pose_topic_is_chosen_by_its_exact_name_never_a_suffix_and_the_busiest_is_busiest(
    tmp_path, plot_calls
):
    """A TurtleBot3 bag with Nav2 running: /goal_pose (PoseStamped), /amcl_pose and
    /initialpose (PoseWithCovarianceStamped) beside /odom (Odometry, the busiest): none of the
    three is "pose" by a suffix (…_pose, …pose); the name "odom" picks /odom. With no name to go
    by, of two pose topics of 200 and 40 messages the busiest is the 200."""
    others = {"/goal_pose": ("pose", 20), "/amcl_pose": ("covariance", 5),
              "/initialpose": ("covariance", 100)}  # fmt: skip
    _robot_bag(tmp_path / "nav2", "odometry", "/odom", "/cmd_vel", others=others)
    text = (analyze(tmp_path / "nav2", tmp_path / "o") / "summary.md").read_text()
    assert "- pose from /odom (nav_msgs/msg/Odometry), by its name (odom)" in text, text
    assert plot_calls["trajectory"][1][0][:, 0].max() < 5  # not the others' (7, 7)
    _robot_bag(tmp_path / "busy", "pose", "/x/y", "/c/d", others={"/z": ("pose", 5)})
    text = (analyze(tmp_path / "busy", tmp_path / "o2") / "summary.md").read_text()
    assert "- pose from /x/y (geometry_msgs/msg/PoseStamped), the busiest of 2" in text, text
