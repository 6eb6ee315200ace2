"""``tdavq analyze BAG``: figures and a summary from a rosbag2 bag of a run.

Reads any rosbag2 directory (ours, or ``ros2 bag record`` on the robot) with ``rosbags``. The
planner's topics are found by name suffix (``/trial``, ``/snapshot``, ``/decision``), so
namespaced runs work too. The pose may be geometry_msgs/PoseStamped, nav_msgs/Odometry or
geometry_msgs/PoseWithCovarianceStamped and the commands Twist or TwistStamped, on any topic:
given (``--pose-topic``, ``--cmd-topic``), else the ones the planner said it used (its
``/diagnostics`` inputs: ``topic_pose``, ``topic_cmd_vel``), else by name (``pose``, ``odom``,
``amcl_pose``; ``cmd_vel``), else the only one of its types. No ROS import.
"""

from __future__ import annotations

import itertools
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.bags.layouts import TRIAL_FIELDS, decision_rows, snapshot_from_msg
from tdavq_ros.bags.mcap import mcap_is_complete, repair_mcap
from tdavq_ros.plots import moving_average
from tdavq_ros.training.tasks import COMPASS, EIGHT


class BagError(ValueError):
    """A bag that cannot be analysed; the message names the file or what is missing."""


POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
)
CMD_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist")
#: names a pose or command topic is looked for by, in order, when nothing names it
POSE_NAMES, CMD_NAMES = ("pose", "odom", "amcl_pose"), ("cmd_vel",)


@dataclass
class BagData:
    trials: list[tuple[int, list[float]]] = field(default_factory=list)  # (recv ns, row)
    snapshot: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    poses: list[tuple[int, float, float]] = field(default_factory=list)  # (recv ns, x, y)
    cmd_stamps: list[float] = field(default_factory=list)  # header stamps (s)
    cmd_recv: list[int] = field(default_factory=list)
    #: the world from nav_msgs/OccupancyGrid ``map``: (occupied[row, col], x0, y0, res), metres
    occupancy: tuple[np.ndarray, float, float, float] | None = None
    counts: dict[str, int] = field(default_factory=dict)
    #: ~/decision rows: [t_start, t_end, action, outcome, progress, trial, turn_time]
    decisions: list[list[float]] = field(default_factory=list)
    #: which topics the pose and the commands came from: "name (type), how it was chosen"
    sources: dict[str, str] = field(default_factory=dict)


def _topic(conns: list[Any], suffix: str, msgtype: str) -> Any | None:
    for c in conns:
        if (
            c.topic == suffix or c.topic.endswith("/" + suffix.lstrip("/"))
        ) and c.msgtype == msgtype:
            return c
    return None


def _named(conns: list[Any], name: str, types: tuple[str, ...]) -> list[Any]:
    """Connections of one of ``types`` on topic ``name`` (exactly, or as a namespaced
    suffix)."""
    name = name.strip()
    return [c for c in conns if c.msgtype in types
            and (c.topic == name or c.topic.endswith("/" + name.strip("/")))]  # fmt: skip


def _said_topics(reader: Any, conns: list[Any], ts: Any) -> dict[str, str]:
    """The planner's own word on its input and output topics: its first ``/diagnostics``
    inputs status with ``topic_*`` keys."""
    diag = [c for c in conns if c.msgtype == "diagnostic_msgs/msg/DiagnosticArray"]
    if not diag:
        return {}
    for conn, _, raw in reader.messages(connections=diag):
        msg = ts.deserialize_cdr(raw, conn.msgtype)
        for st in msg.status:
            if st.name.endswith(": inputs"):
                said = {kv.key[6:]: kv.value for kv in st.values if kv.key.startswith("topic_")}
                if said:
                    return said
    return {}


def _choose(conns: list[Any], what: str, given: str | None, said: str | None,
            names: tuple[str, ...], types: tuple[str, ...]) -> tuple[Any | None, str]:  # fmt: skip
    """The connection to read ``what`` from, and how it was chosen. BagError when the topic
    given is not in the bag with one of the types."""
    typed = [c for c in conns if c.msgtype in types]
    if given:
        got = _named(conns, given, types)
        if not got:
            have = ", ".join(f"{c.topic} ({c.msgtype})" for c in typed) or "none"
            raise BagError(f"--{what}-topic {given}: no such topic of type {' or '.join(types)} "
                           f"in the bag; its {what} topics: {have}")  # fmt: skip
        return got[0], "as given"
    if said and (got := _named(conns, said, types)):
        return got[0], "the topic the planner used"
    for name in names:
        if got := _named(conns, name, types):
            return got[0], f"by its name ({name})"
    if len(typed) == 1:
        return typed[0], "the only one of its types"
    if typed:  # several and none named: the busiest, said in the summary
        return max(typed, key=lambda c: c.msgcount), f"the busiest of {len(typed)}"
    return None, ""


def read_bag(
    bag: str | os.PathLike[str], pose_topic: str | None = None, cmd_topic: str | None = None
) -> BagData:
    """A bag's run data; ``pose_topic`` / ``cmd_topic`` name the topics to read the pose and
    the commands from (else chosen as the module says)."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.typesys import Stores, get_typestore

    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such file or directory")
    if not bag.is_dir() or not (bag / "metadata.yaml").is_file():
        raise BagError(f"{bag}: not a rosbag2 bag (a directory with metadata.yaml)")
    for f in bag.glob("*.mcap"):
        if not mcap_is_complete(f):  # a recorder killed hard: terminate the file, keep all
            try:
                dropped = repair_mcap(f)
            except ValueError as e:
                raise BagError(f"{bag}: unreadable (truncated or corrupt?): {e}") from None
            print(
                f"note: {f.name} had no end (recorder killed?); terminated it in place, "
                f"{dropped} bytes of torn tail dropped",
                file=sys.stderr,
            )
    ts = get_typestore(Stores.ROS2_JAZZY)
    data = BagData()
    try:
        with Reader(bag) as reader:
            conns = list(reader.connections)
            data.counts = {c.topic: c.msgcount for c in conns}
            said = _said_topics(reader, conns, ts)
            pose, how_pose = _choose(conns, "pose", pose_topic, said.get("pose"), POSE_NAMES,
                                     POSE_TYPES)  # fmt: skip
            cmd, how_cmd = _choose(conns, "cmd", cmd_topic, said.get("cmd_vel"), CMD_NAMES,
                                   CMD_TYPES)  # fmt: skip
            for key, c, how in (("pose", pose, how_pose), ("cmd_vel", cmd, how_cmd)):
                if c is not None:
                    data.sources[key] = f"{c.topic} ({c.msgtype}), {how}"
            want = {
                "trial": _topic(conns, "/trial", "std_msgs/msg/Float64MultiArray"),
                "decision": _topic(conns, "/decision", "std_msgs/msg/Float64MultiArray"),
                "snapshot": _topic(conns, "/snapshot", "std_msgs/msg/Float64MultiArray"),
                "pose": pose,
                "map": _topic(conns, "map", "nav_msgs/msg/OccupancyGrid"),
                "cmd_vel": cmd,
            }
            found = {k: c for k, c in want.items() if c is not None}
            if not found:
                topics = ", ".join(sorted(data.counts)) or "none"
                raise BagError(
                    f"{bag}: none of the expected topics (~/trial, ~/snapshot, pose, cmd_vel) "
                    f"are in the bag; it has: {topics}"
                )
            by_id = {c.id: k for k, c in found.items()}
            for conn, t, raw in reader.messages(connections=list(found.values())):
                kind = by_id[conn.id]
                msg = ts.deserialize_cdr(raw, conn.msgtype)
                if kind == "trial":
                    if msg.layout.dim and msg.layout.dim[0].label == TRIAL_FIELDS:
                        data.trials.append((t, [float(v) for v in msg.data]))
                elif kind == "decision":
                    data.decisions += decision_rows(msg)
                elif kind == "snapshot":
                    data.snapshot = snapshot_from_msg(msg)
                elif kind == "map":
                    info = msg.info
                    occ = np.asarray(msg.data, dtype=np.int16).reshape(info.height, info.width)
                    o = info.origin.position
                    data.occupancy = (occ >= 50, float(o.x), float(o.y), float(info.resolution))
                elif kind == "pose":
                    p = (
                        msg.pose.position
                        if hasattr(msg.pose, "position")
                        else msg.pose.pose.position
                    )
                    data.poses.append((t, p.x, p.y))
                elif hasattr(msg, "header"):
                    data.cmd_stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                    data.cmd_recv.append(t)
                else:
                    data.cmd_recv.append(t)
    except ReaderError as e:
        raise BagError(f"{bag}: unreadable (truncated or corrupt?): {e}") from None
    except (OSError, EOFError, KeyError, ValueError) as e:
        if isinstance(e, BagError):
            raise
        raise BagError(f"{bag}: unreadable (truncated or corrupt?): {e}") from None
    if not (data.trials or data.snapshot or data.poses or data.cmd_recv):
        raise BagError(
            f"{bag}: it lists {', '.join(sorted(c.topic for c in found.values()))} "
            "but none of their messages could be read (truncated bag?)"
        )
    return data


def analyze(
    bag: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    pose_topic: str | None = None,
    cmd_topic: str | None = None,
) -> Path:
    """Write the figures and summary.md for a bag; returns the output folder."""
    bag = Path(bag)
    data = read_bag(bag, pose_topic, cmd_topic)
    out = Path(out) if out else bag.parent / f"{bag.name}_analysis"
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# Analysis of `{bag}`", "", "| topic | messages |", "|---|---|"]
    lines += [f"| {t} | {n} |" for t, n in sorted(data.counts.items())]
    lines += [""]
    lines += [f"- {k} from {v}" for k, v in data.sources.items()]
    missing = []
    if data.trials:
        rows = np.array([r for _, r in data.trials])
        steps, success, cells = rows[:, 1], rows[:, 3], rows[:, 4]
        plots.curves(
            {"run": [steps]},
            out / "learning.png",
            "Steps per trial",
            "steps (20-trial mean)",
            window=20,
            logy=True,
        )
        plots.curves(
            {"run": [success]},
            out / "success.png",
            "Success rate",
            "success over 100 trials",
            window=100,
            hline=0.9,
            hline_label="90 %",
        )
        plots.curves({"run": [cells]}, out / "cells.png", "Cells per trial", "cells")
        last = success[-100:]
        ok_steps = steps[-100:][last > 0]
        lines += [
            f"- trials: {len(rows)} (trial {int(rows[0, 0])} to {int(rows[-1, 0])})",
            f"- success over the last {len(last)} trials: {last.mean():.0%}",
            f"- median steps of the last successful trials: {np.median(ok_steps):.0f}"
            if len(ok_steps)
            else "- no success yet",
            f"- cells at the end: {int(cells[-1])} (max {int(cells.max())})",
            f"- final moving-average success (100): {moving_average(success, 100)[-1]:.0%}",
        ]
    else:
        missing.append("~/trial (per-trial summaries)")
    if data.snapshot is not None:
        cw, q, scale = data.snapshot
        dirs = COMPASS if q.shape[1] == 4 else EIGHT
        unit = float(scale[0])
        paths = _trial_paths(data, 3)
        plots.partition_arrays(
            cw,
            q,
            scale,
            dirs,
            unit,
            out / "partition.png",
            "Partition from the last snapshot",
            paths,
            occupancy=data.occupancy,
        )
        lines.append(f"- last codebook snapshot: {len(cw)} codewords, {q.shape[1]} actions")
    else:
        missing.append("~/snapshot (codebook)")
    if data.decisions:
        lines.append(_decisions(data.decisions, out))
    if len(data.cmd_stamps) > 2:
        per = np.diff(np.array(data.cmd_stamps)) * 1e3
        per = per[per > 0]
        plots.histogram(
            per, out / "tick_period.png", "Control tick period (cmd_vel stamps)", "period (ms)"
        )
        lines.append(
            f"- tick period: p50 {np.percentile(per, 50):.3f} ms, p99 "
            f"{np.percentile(per, 99):.3f} ms ({len(per)} ticks)"
        )
    if data.cmd_recv and data.poses:
        lat = _latencies(data) * 1e3
        if len(lat):
            plots.histogram(
                lat,
                out / "latency.png",
                "Observation-to-command latency (receive times)",
                "latency (ms)",
            )
            lines.append(
                f"- observation-to-command latency: p50 {np.percentile(lat, 50):.3f} "
                f"ms, p99 {np.percentile(lat, 99):.3f} ms"
            )
    if data.poses:
        xy = np.array([(p[1], p[2]) for p in data.poses])
        plots.trajectory(xy, out / "trajectory.png", "Where the robot went", data.occupancy)
    if not data.poses:
        missing.append("pose")
    if not data.cmd_recv:
        missing.append("cmd_vel")
    if missing:
        lines += ["", f"Not in the bag (figures skipped): {', '.join(missing)}."]
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in sorted(out.glob("*.png"))]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return out


def _trial_paths(data: BagData, n: int) -> list[np.ndarray]:
    """Pose paths of the last n trials: cut at the trial summaries' receive times, and at the
    reset inside each window (a jump far beyond a step), so no line joins two trials."""
    if not data.poses:
        return []
    t = np.array([p[0] for p in data.poses])
    xy = np.array([(p[1], p[2]) for p in data.poses])
    ends = [tt for tt, _ in data.trials] or [t[-1]]
    bounds = [t[0] - 1, *ends]
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    moved = step[step > 1e-9]
    jump = 3.0 * float(np.median(moved)) if len(moved) else np.inf
    paths = []
    for a, b in list(itertools.pairwise(bounds))[-n:]:  # (also with fewer than n trials)
        idx = np.flatnonzero((t > a) & (t <= b))
        if len(idx) < 2:
            continue
        seg = xy[idx]
        cuts = np.flatnonzero(np.linalg.norm(np.diff(seg, axis=0), axis=1) > jump)
        start = cuts[-1] + 1 if len(cuts) else 0  # the trial's own poses: after its reset
        if len(seg) - start > 1:
            paths.append(seg[start:])
    return paths


def _latencies(data: BagData) -> np.ndarray:
    """For each command: its receive time minus that of the newest pose before it."""
    pt = np.array([p[0] for p in data.poses])
    ct = np.array(data.cmd_recv)
    idx = np.searchsorted(pt, ct, side="right") - 1
    ok = idx >= 0
    lat = (ct[ok] - pt[idx[ok]]) * 1e-9
    return lat[lat >= 0]


def _decisions(rows: list[list[float]], out: Path) -> str:
    """The moves' outcomes and durations (``~/decision``): a line of summary and a figure."""
    d = np.array(rows)
    dur = (d[:, 1] - d[:, 0]) * 1e3
    plots.histogram(dur, out / "move_time.png", "Time per decision (one move)", "move time (ms)")
    share = [100.0 * float(np.mean(d[:, 3] == k)) for k in range(6)]
    span = d[-1, 1] - d[0, 1]
    rate = f", {(len(d) - 1) / span:.1f} decisions/s" if span > 0 else ""
    more = ""  # a differential base's blocked turns, a scanner's obstacles, time turning
    if share[3] or share[4]:
        more += f", turn blocked {share[3]:.0f} %, obstacle {share[4]:.0f} %"
    if share[5]:  # a localiser's jumps ended moves (map_pose)
        more += f", relocalised {share[5]:.0f} %"
    turning = float(d[:, 6].sum()) if d.shape[1] > 6 else 0.0
    total = float((d[:, 1] - d[:, 0]).sum())
    if turning > 0 and total > 0:
        more += f"; turning in place {100 * turning / total:.0f} % of the move time"
    return (
        f"- decisions (moves): {len(d)}: reached {share[0]:.0f} %, blocked {share[1]:.0f} %, "
        f"timed out {share[2]:.0f} %{more}; move time p50 {np.percentile(dur, 50):.1f} ms{rate}"
    )
