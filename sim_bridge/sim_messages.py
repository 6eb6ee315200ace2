"""Messages the sim node builds from its world (the map, the range ring), SI units."""

from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import LaserScan

from tdavq_ros.nodes import ros_io


def occupancy_msg(world: Any, frame: str, now: float) -> OccupancyGrid:
    """The walls (mazes) or the surface and hole (peg) as nav_msgs/OccupancyGrid, SI."""
    occ, x0, y0, res = world.occupancy()
    L = world.unit
    m = OccupancyGrid()
    m.header.frame_id = frame
    m.header.stamp = ros_io.s_to_stamp(now)
    m.info.resolution = float(res * L)
    m.info.height, m.info.width = occ.shape
    m.info.origin.position.x, m.info.origin.position.y = float(x0 * L), float(y0 * L)
    m.info.origin.orientation.w = 1.0
    m.data = (occ.astype("int8") * 100).ravel().tolist()
    return m


def scan_msg(ranges: Any, heading: float, range_max: float, frame: str, stamp: Time) -> LaserScan:
    """The ring of beams as sensor_msgs/LaserScan in the base's frame: the world casts them at
    fixed angles from east, so in a base turned by ``heading`` they start at minus it."""
    scan = LaserScan()
    scan.header.stamp, scan.header.frame_id = stamp, frame
    n = len(ranges)
    scan.angle_min = -heading
    scan.angle_increment = 2 * math.pi / max(n, 1)
    scan.angle_max = scan.angle_min + scan.angle_increment * (n - 1)
    scan.range_min = 0.0
    scan.range_max = float(range_max)
    scan.ranges = [float(v) for v in ranges]
    return scan
