"""A map from a bag: the last nav_msgs/OccupancyGrid it recorded (a map_server's or a SLAM
node's ``/map``), as an occupancy map (``training/maps.py``), read with rosbags."""

from __future__ import annotations

import os
from pathlib import Path

from tdavq_ros.training.maps import OccupancyMap, from_grid

GRID = "nav_msgs/msg/OccupancyGrid"


def map_from_bag(bag: str | os.PathLike[str], topic: str | None = None) -> OccupancyMap:
    """The last OccupancyGrid on ``topic`` (default: the bag's only OccupancyGrid topic, else
    ``/map``). ValueError naming the bag and what it has when there is none."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.typesys import Stores, get_typestore

    bag = Path(bag)
    if not (bag / "metadata.yaml").is_file():
        raise ValueError(f"{bag}: not a rosbag2 bag (a directory with metadata.yaml)")
    ts = get_typestore(Stores.ROS2_JAZZY)
    try:
        with Reader(bag) as reader:
            grids = [c for c in reader.connections if c.msgtype == GRID]
            if topic is not None:
                chosen = [c for c in grids if c.topic == topic]
            else:
                chosen = grids if len(grids) == 1 else [c for c in grids if c.topic == "/map"]
            if not chosen:
                have = ", ".join(sorted(c.topic for c in grids)) or "none"
                raise ValueError(f"{bag}: no OccupancyGrid on {topic or '/map'}; its "
                                 f"OccupancyGrid topics: {have}")  # fmt: skip
            last = None
            for conn, _, raw in reader.messages(connections=chosen):
                last = ts.deserialize_cdr(raw, conn.msgtype), conn.topic
    except ReaderError as e:
        raise ValueError(f"{bag}: unreadable ({e})") from None
    if last is None:
        raise ValueError(f"{bag}: {chosen[0].topic} holds no message")
    msg, name = last
    i, o = msg.info, msg.info.origin.position
    return from_grid(msg.data, i.width, i.height, i.resolution, (o.x, o.y), f"{bag}:{name}")
