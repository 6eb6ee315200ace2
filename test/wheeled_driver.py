"""A robot driver written for the tests: PyBullet's Husky (a skid-steer URDF with wheel physics,
nothing of the project's own motion model) in a walled room, run free on ``/clock`` as Gazebo
runs, speaking what a TurtleBot3 or Husky driver speaks.

- ``/cmd_vel`` (geometry_msgs/Twist): ``linear.x`` and ``angular.z`` set the four wheels'
  velocities (skid steer); ``linear.y`` is ignored, as by any differential base; a command
  older than 0.5 s of sim time stops the wheels.
- ``/odom`` (nav_msgs/Odometry, frame ``odom``, child ``base_link``) at 50 Hz of sim time: the
  base's pose and yaw from the physics.
- ``/clock`` every physics step (50 Hz of sim time), at ``--rtf`` times real time; it never
  waits for anybody.
- ``/driver/home`` (std_srvs/Trigger): puts the robot down at rest on a start cell drawn from
  its own seeded stream, with a heading drawn from another.

On SIGINT it writes what it saw to ``--stats`` (JSON): commands, those that carried a
``linear.y`` or an ``angular.z``, physics steps, steps in contact with a wall, sim seconds.
Run it as a separate process::

    ROS_DOMAIN_ID=42 python test/wheeled_driver.py --rtf 20 --stats stats.json
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: the room, in cells of CELL metres: CELLS_X x CELLS_Y, a wall across x = 2 from y = 1 up
CELL, CELLS_X, CELLS_Y = 1.5, 4, 3
WALL = (2.0, 1.0, 2.15, 3.0)  # x0, y0, x1, y1 (cells)
STARTS = [(0.5, 0.5), (0.5, 1.5), (0.5, 2.5)]  # cell centres of the left column
ROOM_TASK = f"""
tdavq_planner:
  ros__parameters:
    use_sim_time: true
    drive: differential
    stamped: false
    pose_type: odometry
    frame_id: odom
    reset_service: /driver/home
    control_rate: 10.0
    speed: 0.8
    rotate_to_heading_angular_vel: 4.0
    max_angular_accel: 0.0
    rotate_to_heading_min_angle: 0.15
    stall_time: 1.5
    input_timeout: 2.0
    task:
      kind: maze
      unit: {CELL}
      step: 1.0
      goal: [3.0, 0.0, 4.0, 3.0]
      workspace: [0.0, 0.0, 4.0, 3.0]
    learner:
      chi: 0.4
      delta: 1.5
      alpha: 0.3
      gamma: 0.9
      lam: 0.8
      epsilon_start: 0.4
      epsilon_end: 0.05
      epsilon_decay_trials: 20
    run:
      trials: 1000
      max_steps: 25
"""
DT = 0.02  # physics step (s)
R, TRACK = 0.1651, 0.555  # the Husky's wheel radius and track (m)
LEFT, RIGHT = (2, 4), (3, 5)  # its wheel joints


class Husky:
    def __init__(self, seed: int) -> None:
        import pybullet as pb
        import pybullet_data

        self.pb = pb
        self.cid = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.cid)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.cid)
        pb.setTimeStep(DT, physicsClientId=self.cid)
        pb.loadURDF("plane.urdf", physicsClientId=self.cid)
        W, H = CELLS_X * CELL, CELLS_Y * CELL
        self.walls = [self._box(*r) for r in ((-0.2, -0.2, W + 0.2, 0.0), (-0.2, H, W + 0.2,
                      H + 0.2), (-0.2, 0.0, 0.0, H), (W, 0.0, W + 0.2, H),
                      tuple(v * CELL for v in WALL))]  # fmt: skip
        self.robot = pb.loadURDF("husky/husky.urdf", [0.75, 0.75, 0.1], physicsClientId=self.cid)
        self.starts = np.random.default_rng(seed)
        self.headings = np.random.default_rng([seed, 1])
        self.home()

    def _box(self, x0, y0, x1, y1):
        pb = self.pb
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[(x1 - x0) / 2, (y1 - y0) / 2,
                                        0.5], physicsClientId=self.cid)  # fmt: skip
        return pb.createMultiBody(0, shape, -1, [(x0 + x1) / 2, (y0 + y1) / 2, 0.5],
                                  physicsClientId=self.cid)  # fmt: skip

    def home(self) -> tuple[float, float]:
        pb = self.pb
        cx, cy = STARTS[int(self.starts.integers(len(STARTS)))]
        yaw = float(self.headings.uniform(-math.pi, math.pi))
        x, y = cx * CELL, cy * CELL
        pb.resetBasePositionAndOrientation(self.robot, [x, y, 0.05],
                                           pb.getQuaternionFromEuler([0, 0, yaw]),
                                           physicsClientId=self.cid)  # fmt: skip
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        self.wheels(0.0, 0.0)
        for _ in range(10):  # settle onto the plane
            pb.stepSimulation(physicsClientId=self.cid)
        return x, y

    def wheels(self, v: float, w: float) -> None:
        pb = self.pb
        for joints, speed in ((LEFT, (v - w * TRACK / 2) / R), (RIGHT, (v + w * TRACK / 2) / R)):
            for j in joints:
                pb.setJointMotorControl2(self.robot, j, pb.VELOCITY_CONTROL,
                                         targetVelocity=speed, force=100.0,
                                         physicsClientId=self.cid)  # fmt: skip

    def step(self) -> bool:
        """One physics step; True if the robot touches a wall."""
        pb = self.pb
        pb.stepSimulation(physicsClientId=self.cid)
        return any(pb.getContactPoints(self.robot, w, physicsClientId=self.cid)
                   for w in self.walls)  # fmt: skip

    def pose(self):
        p, q = self.pb.getBasePositionAndOrientation(self.robot, physicsClientId=self.cid)
        v, w = self.pb.getBaseVelocity(self.robot, physicsClientId=self.cid)
        return p, q, v, w


def main() -> None:
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from tdavq_ros.nodes import ros_io

    ap = argparse.ArgumentParser()
    ap.add_argument("--rtf", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stats", default="")
    args = ap.parse_args()
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("wheeled_driver")
    husky = Husky(args.seed)
    stats = {"commands": 0, "with_linear_y": 0, "with_angular_z": 0, "steps": 0,
             "contact_steps": 0, "resets": 0, "sim_s": 0.0}  # fmt: skip
    t = [1.0]  # sim time
    cmd = {"v": 0.0, "w": 0.0, "t": -1e9}
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    odom_pub = node.create_publisher(Odometry, "/odom", ros_io.SENSOR_QOS)
    clock, odom = Clock(), Odometry()
    odom.header.frame_id, odom.child_frame_id = "odom", "base_link"

    def on_cmd(m: Twist) -> None:
        stats["commands"] += 1
        stats["with_linear_y"] += m.linear.y != 0.0
        stats["with_angular_z"] += m.angular.z != 0.0
        cmd.update(v=m.linear.x, w=m.angular.z, t=t[0])
        husky.wheels(m.linear.x, m.angular.z)

    def on_home(req, resp):
        x, y = husky.home()
        stats["resets"] += 1
        cmd.update(v=0.0, w=0.0, t=-1e9)
        resp.success, resp.message = True, f"home at ({x:.2f}, {y:.2f})"
        return resp

    def tick() -> None:
        if t[0] - cmd["t"] > 0.5 and (cmd["v"] or cmd["w"]):
            cmd.update(v=0.0, w=0.0)
            husky.wheels(0.0, 0.0)
        stats["contact_steps"] += husky.step()
        stats["steps"] += 1
        t[0] += DT
        ros_io.set_stamp(clock.clock, t[0])
        clock_pub.publish(clock)
        p, q, v, w = husky.pose()  # odometry every step: 50 Hz of sim time
        ros_io.set_stamp(odom.header.stamp, t[0])
        pp = odom.pose.pose
        pp.position.x, pp.position.y = p[0], p[1]
        pp.orientation.x, pp.orientation.y, pp.orientation.z, pp.orientation.w = q
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = math.hypot(v[0], v[1]), w[2]
        odom_pub.publish(odom)

    node.create_subscription(Twist, "/cmd_vel", on_cmd, ros_io.COMMAND_QOS)
    node.create_service(Trigger, "/driver/home", on_home)
    steady = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)
    node.create_timer(DT / args.rtf, tick, clock=steady)
    stop = ros_io.Exit()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, stop.on_signal)
    ex = ros_io.make_executor("events")
    ex.add_node(node)
    print("driver up", flush=True)
    t0 = time.monotonic()
    try:
        ros_io.spin(ex, stop, node.context)
    finally:
        stats["sim_s"] = t[0] - 1.0
        stats["wall_s"] = time.monotonic() - t0
        if args.stats:
            Path(args.stats).write_text(json.dumps(stats))
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
