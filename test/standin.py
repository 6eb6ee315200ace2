"""A robot driver written for the tests with plain rclpy (no PyBullet), and the task files it fits.

A point robot in an empty 10 x 10 m box that moves 0.5 m per command in the commanded direction,
publishes ``pose`` (and a zero ``wrench``) with wall-clock stamps, and offers a reset service.
It speaks only the topic contract. Run it as a separate process (so a test can SIGKILL it)::

    ROS_DOMAIN_ID=42 python test/standin.py [--wrench] [--no-reset]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from std_srvs.srv import Trigger

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tdavq_ros.nodes import ros_io

BOX_TASK = """
tdavq_planner:
  ros__parameters:
    control_rate: {rate}
    reset_service: /driver/home
    input_timeout: 0.3
    task:
      kind: {kind}
      unit: 0.5
      step: 1.0
      goal: [16.0, 16.0, 20.0, 20.0]
      workspace: [0.0, 0.0, 20.0, 20.0]
      max_force: 100.0
      max_torque: 4.0
    learner:
      chi: 0.4
      delta: 1.5
      epsilon_start: 0.2
      epsilon_end: 0.2
    run:
      trials: 1000
      max_steps: {max_steps}
      merge_every: 0
"""


def box_task(path: Path, rate: float = 50.0, max_steps: int = 60, kind: str = "maze") -> Path:
    path.write_text(BOX_TASK.format(rate=rate, max_steps=max_steps, kind=kind))
    return path


class StandInDriver:
    def __init__(self, node, wrench: bool = False, nan_every: int = 0, reset: bool = True):
        self.node, self.nan_every = node, nan_every
        self.pos = [0.25, 0.25]
        self.cmds: list[tuple[float, float, float]] = []  # (stamp, vx, vy)
        self.pose_pub = node.create_publisher(PoseStamped, "pose", ros_io.SENSOR_QOS)
        self.wrench_pub = (
            node.create_publisher(WrenchStamped, "wrench", ros_io.SENSOR_QOS) if wrench else None
        )
        node.create_subscription(TwistStamped, "cmd_vel", self.on_cmd, ros_io.COMMAND_QOS)
        if reset:
            node.create_service(Trigger, "/driver/home", self.on_reset)
        self.resets = 0
        self.sent = 0
        self.timer = node.create_timer(0.01, self.publish)

    def on_cmd(self, msg):
        vx, vy = msg.twist.linear.x, msg.twist.linear.y
        self.cmds.append((ros_io.stamp_to_s(msg.header.stamp), vx, vy))
        n = math.hypot(vx, vy)
        if n > 0:
            self.pos = [
                min(max(self.pos[0] + 0.5 * vx / n, 0.25), 9.75),
                min(max(self.pos[1] + 0.5 * vy / n, 0.25), 9.75),
            ]

    def on_reset(self, req, resp):
        self.pos = [0.25, 0.25]
        self.resets += 1
        resp.success = True
        return resp

    def pose_msg(self, stamp) -> PoseStamped:
        m = PoseStamped()
        m.header.stamp = stamp
        m.header.frame_id = "map"
        m.pose.position.x, m.pose.position.y = self.pos
        return m

    def publish(self):
        self.sent += 1
        m = self.pose_msg(self.node.get_clock().now().to_msg())
        if self.nan_every and self.sent % self.nan_every == 0:
            m.pose.position.x = float("nan")
        if self.wrench_pub:
            w = WrenchStamped()
            w.header = m.header
            self.wrench_pub.publish(w)
        self.pose_pub.publish(m)


def main() -> None:
    import rclpy

    ap = argparse.ArgumentParser()
    ap.add_argument("--wrench", action="store_true")
    ap.add_argument("--no-reset", action="store_true")
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("standin_driver")
    StandInDriver(node, wrench=args.wrench, reset=not args.no_reset)
    print("driver up", flush=True)
    rclpy.spin(node)


if __name__ == "__main__":
    main()
