"""A map from a live topic: the first nav_msgs/OccupancyGrid on ``/map`` (latched, as
map_server and slam_toolbox publish it: reliable, transient local), as an occupancy map."""

from __future__ import annotations

import time

from tdavq_ros.training.maps import OccupancyMap, from_grid


def map_from_topic(topic: str = "/map", timeout: float = 10.0) -> OccupancyMap:
    """Wait up to ``timeout`` s for one OccupancyGrid; ValueError when none comes."""
    import rclpy
    from nav_msgs.msg import OccupancyGrid
    from rclpy.context import Context

    from tdavq_ros.nodes import ros_io

    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("tdavq_map_saver", context=ctx)
    got: list = []
    node.create_subscription(OccupancyGrid, topic, got.append, ros_io.LATCHED_QOS)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    end = time.monotonic() + timeout
    try:
        while not got and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if not got:
        raise ValueError(f"no nav_msgs/OccupancyGrid on {topic} within {timeout:g} s (is a "
                         "map_server or SLAM node running, on this ROS_DOMAIN_ID?)")  # fmt: skip
    msg = got[-1]
    i, o = msg.info, msg.info.origin.position
    return from_grid(msg.data, i.width, i.height, i.resolution, (o.x, o.y), topic)
