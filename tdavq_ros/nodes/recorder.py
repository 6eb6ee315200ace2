"""The ``tdavq_recorder`` node: a rosbag2 recorder built on ``rosbags`` (no rosbag2 needed).

Subscribes to a list of topics (raw: the serialized bytes are stored untouched, with the receive
time), discovers each topic's type from the graph, and writes a standard rosbag2 directory
(``metadata.yaml`` + MCAP by default, Jazzy's default; ``storage: sqlite3`` as an option) that
``ros2 bag``, ``rosbags`` and the ``mcap`` tools read.

Crash safety: every ``flush_period`` seconds the pending messages are written out (the open MCAP
chunk is closed and fsynced, or the sqlite3 transaction committed) and ``metadata.yaml`` is
rewritten (atomically) with the counts so far. Ctrl-C or SIGTERM closes the bag cleanly. After a
``kill -9`` the bag stays readable up to the last flush: at most ``flush_period`` seconds of
messages are lost (and the MCAP file has no summary section; readers scan it instead).
"""

from __future__ import annotations

import os
import sys
import time
from io import StringIO
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2 import writer as rb_writer
from rosbags.typesys import Stores, get_typestore

from tdavq_ros.nodes import ros_io

DEFAULT_TOPICS = [
    "pose",
    "range",
    "wrench",
    "cmd_vel",
    "/tdavq_planner/codebook",
    "/tdavq_planner/trial",
    "/tdavq_planner/snapshot",
    "/diagnostics",
    "map",
]


def get_message(msgtype: str) -> Any:
    """'pkg/msg/Name' -> the message class (as rosidl_runtime_py does)."""
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("tdavq_recorder")
        d = ros_io.descriptor
        self.topics = list(
            self.declare_parameter(
                "topics",
                DEFAULT_TOPICS,
                d(
                    "topics",
                    "topics to record (relative names resolve in the node's namespace)",
                    DEFAULT_TOPICS,
                ),
            ).value
        )
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = self.declare_parameter(
            "out", f"tdavq_bag_{stamp}", d("out", "bag directory to create (must not exist)", "")
        ).value
        storage = self.declare_parameter(
            "storage", "mcap", d("storage", "mcap (Jazzy's default) or sqlite3", "")
        ).value
        self.flush_period = self.declare_parameter(
            "flush_period",
            0.5,
            d("flush_period", "s between flushes (the most a kill -9 can lose)", 0.5, 0.01, 3600.0),
        ).value
        if storage not in ("mcap", "sqlite3"):
            raise ValueError(f"storage must be mcap or sqlite3, got {storage!r}")
        self.out = Path(out)
        if self.out.exists():
            raise ValueError(f"out: {self.out} exists already (a bag is never overwritten)")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.writer = Writer(self.out, version=9, storage_plugin=plugin)
        self.writer.open()
        self.conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self.pending: set[str] = {self.resolve_topic_name(t) for t in self.topics}
        self.closed = False
        self._write_metadata()
        self.create_timer(0.2, self._discover)
        self.create_timer(self.flush_period, self.flush)
        self._discover()
        self.get_logger().info(f"recording {len(self.topics)} topics to {self.out} ({storage})")

    def resolve_topic_name(self, topic: str) -> str:
        if topic.startswith("/"):
            return topic
        ns = self.get_namespace().rstrip("/")
        return f"{ns}/{topic}"

    def _discover(self) -> None:
        if not self.pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in sorted(self.pending):
            types = graph.get(topic)
            if not types:
                continue
            msgtype = types[0]
            if msgtype not in self.typestore.types:
                self.get_logger().warn(f"{topic}: type {msgtype} unknown to rosbags; skipped")
                self.pending.discard(topic)
                continue
            self._subscribe(topic, msgtype)
            self.pending.discard(topic)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        infos = self.get_publishers_info_by_topic(topic)
        reliable = any(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        qos = QoSProfile(
            depth=1000,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        conn = self.writer.add_connection(topic, msgtype, typestore=self.typestore)
        self.conns[topic] = conn
        self.counts[topic] = 0
        write = self.writer.write
        clock = time.time_ns

        def cb(data: bytes, conn: Any = conn, topic: str = topic) -> None:
            write(conn, clock(), data)
            self.counts[topic] += 1

        self.create_subscription(
            get_message(msgtype),
            topic,
            cb,
            qos,
            raw=True,
            event_callbacks=ros_io.warn_only_sub(self.get_logger(), topic),
        )

    def flush(self) -> None:
        """Make everything received so far durable, and metadata.yaml say so."""
        if self.closed:
            return
        st = self.writer.storage
        if hasattr(st, "close_chunk"):  # MCAP: write out the open chunk
            if st.chunk.bio.tell():
                st.close_chunk()
            st.bio.flush()
            os.fsync(st.bio.fileno())
        elif hasattr(st, "conn"):  # sqlite3
            st.conn.commit()
        self._write_metadata()

    def _write_metadata(self) -> None:
        w = self.writer
        from ruamel.yaml import YAML

        dump_qos = rb_writer.dump_qos_v9
        start = w.min_timestamp if w.counts else 0
        duration = max(0, w.max_timestamp - w.min_timestamp) if w.counts else 0
        count = sum(w.counts.values())
        name = w.storage.path.name
        meta = {
            "rosbag2_bagfile_information": {
                "version": w.version,
                "storage_identifier": w.storage_plugin.name.lower(),
                "relative_file_paths": [name],
                "duration": {"nanoseconds": duration},
                "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": count,
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": c.topic,
                            "type": c.msgtype,
                            "serialization_format": c.ext.serialization_format,
                            "offered_qos_profiles": dump_qos(c.ext.offered_qos_profiles),
                            "type_description_hash": c.digest,
                        },
                        "message_count": w.counts.get(c.id, 0),
                    }
                    for c in w.connections
                ],
                "compression_format": "",
                "compression_mode": "",
                "files": [
                    {
                        "path": name,
                        "starting_time": {"nanoseconds_since_epoch": start},
                        "duration": {"nanoseconds": duration},
                        "message_count": count,
                    }
                ],
                "custom_data": None,
                "ros_distro": "jazzy",
            }
        }
        yaml = YAML(typ="safe")
        yaml.default_flow_style = False
        buf = StringIO()
        yaml.dump(meta, buf)
        tmp = w.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(buf.getvalue())
        tmp.replace(w.metapath)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.writer.close()
            total = sum(self.counts.values())
            # print, not the ROS logger: the context may already be shut down here
            print(
                f"tdavq_recorder: closed {self.out}: {total} messages on {len(self.counts)} topics",
                file=sys.stderr,
                flush=True,
            )


def main(args: list[str] | None = None) -> int:
    return ros_io.run_node(Recorder, "tdavq_recorder", args, on_exit=lambda node: node.close())


if __name__ == "__main__":
    sys.exit(main())
