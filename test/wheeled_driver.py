"""A robot driver written for the tests: PyBullet's Husky (a skid-steer URDF with wheel physics,
nothing of the project's own motion model) in a walled room, run free on ``/clock`` as Gazebo
runs, speaking what a TurtleBot3 or Husky driver and Nav2's localiser speak.

Rooms (``--room``, ``ROOMS``): ``husky``, the full-size Husky in 4 x 3 cells of 1.5 m; ``tb3``,
the Husky scaled to a TurtleBot3's footprint (0.12 m radius) in 8 x 6 cells of 0.5 m, one wall,
18 start cells (the three left columns), a mean shortest path of 6.7 moves.

- ``/cmd_vel`` (geometry_msgs/Twist): ``linear.x`` and ``angular.z`` set the four wheels'
  velocities (skid steer), ramped at ``--accel`` (a motor controller's velocity smoother, so the
  base coasts past and stops short); ``linear.y`` is ignored, as by any differential base; a
  command older than 0.5 s of sim time stops the wheels.
- ``/odom`` (nav_msgs/Odometry, frame ``odom``, child ``base_link``) at ``--odom-hz`` of sim
  time: the physics' motion integrated with wheel slip (``--slip``: each period's travel and
  turn off by a relative Gaussian error), so it drifts from the truth, from an odom origin where
  the robot first stood with ``--odom-origin`` (else the map's). The twist is the base's own
  velocity.
- ``/scan`` (sensor_msgs/LaserScan, ``base_scan``, with ``--laser-hz`` > 0): ``--beams`` over
  360 degrees from a scanner on top of the base, ``0.12``-``3.5`` m, Gaussian noise
  ``--laser-noise``; no return is +inf (REP 117).
- ``/amcl_pose`` (geometry_msgs/PoseWithCovarianceStamped, frame ``map``, reliable and transient
  local, with ``--amcl``): as nav2_amcl publishes it, one pose ``--amcl-start`` s of sim time
  after start (latched), then one only after the odometry has moved 0.25 m or turned 0.2 rad
  since the last (update_min_d, update_min_a), stamped with the scan it used and sent
  ``--amcl-lag`` s later; the truth plus ``--amcl-noise``, with its covariance. Every
  ``--amcl-jump-every`` updates its estimate is off by ``--amcl-jump`` m for the next updates
  until the one after, then right again: a relocalisation jump each way.
- ``/clock`` every physics step, at ``--rtf`` times real time; it never waits for anybody.
- ``/driver/home`` (std_srvs/Trigger): puts the robot down at rest on a start cell drawn from
  its own seeded stream, with a heading drawn from another (the same starts for every run of a
  seed: paired). The odometry follows as if the robot had driven there.

On SIGINT it writes what it saw to ``--stats`` (JSON): commands, those that carried a
``linear.y`` or an ``angular.z``, physics steps, steps in contact with a wall and contacts
begun, sim seconds, scans, localiser poses, the sim time of the first localiser pose and of the
first moving command (also in wall seconds since the driver started), the starts, and each
contact (``contact_log``: sim time, true x, y, yaw, the command's v and w, steps). Run it as a
separate process::

    ROS_DOMAIN_ID=42 python test/wheeled_driver.py --room tb3 --rtf 4 --laser-hz 5 --amcl
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

Rect = tuple[float, float, float, float]


@dataclass(frozen=True)
class Room:
    """A walled room in cells of ``cell`` metres: inner walls, the goal and the start cells in
    cells; the Husky at ``scale`` (its URDF's globalScaling)."""

    cell: float
    cells: tuple[int, int]
    walls: tuple[Rect, ...]
    goal: Rect
    starts: tuple[tuple[float, float], ...]
    scale: float


# fmt: off
ROOMS = {
    # a wall across x = 2 from y = 1 up; starts in the left column
    "husky": Room(1.5, (4, 3), ((2.0, 1.0, 2.15, 3.0),), (3.0, 0.0, 4.0, 3.0),
                  ((0.5, 0.5), (0.5, 1.5), (0.5, 2.5)), 1.0),
    # TurtleBot3 scale: a wall 4 cm thick on x = 4 from y = 2 up; the goal the two right
    # columns; the 18 cells of the three left columns as starts
    "tb3": Room(0.5, (8, 6), ((3.96, 2.0, 4.04, 6.0),), (6.0, 0.0, 8.0, 6.0),
                tuple((c + 0.5, r + 0.5) for c in range(3) for r in range(6)), 0.2),
}
# fmt: on
DT = 0.02  # physics step (s)
R, TRACK = 0.17775, 0.555  # the Husky's wheel radius (its collision cylinder) and track (m)
LEFT, RIGHT = (2, 4), (3, 5)  # its wheel joints
RANGE_MIN, RANGE_MAX = 0.12, 3.5  # the laser's (m): a TurtleBot3's LDS-01
UPDATE_MIN_D, UPDATE_MIN_A = 0.25, 0.2  # nav2_amcl's defaults (m, rad)


def room_task(room: str, learner: dict | None = None, **planner: object) -> str:
    """A task file for a room: the planner's section (a differential base on /odom in
    ``odom``, homed by ``/driver/home``, sim time) with ``planner``'s keys added or replaced,
    and ``learner``'s in its learner group."""
    r = ROOMS[room]
    speed = 0.8 if room == "husky" else 0.3
    base = {
        "use_sim_time": True, "drive": "differential", "stamped": False,
        "pose_type": "odometry", "frame_id": "odom", "reset_service": "/driver/home",
        "control_rate": 10.0, "speed": speed, "input_timeout": 2.0,
    }  # fmt: skip
    if room == "husky":
        base.update(rotate_to_heading_angular_vel=4.0, max_angular_accel=0.0,
                    rotate_to_heading_min_angle=0.15, stall_time=1.5)  # fmt: skip
    base.update(planner)
    W, H = r.cells
    lines = ["tdavq_planner:", "  ros__parameters:"]
    lines += [f"    {k}: {json.dumps(v)}" for k, v in base.items()]
    lines += [
        "    task:", "      kind: maze", f"      unit: {r.cell}", "      step: 1.0",
        f"      goal: {list(r.goal)}", f"      workspace: [0.0, 0.0, {W}.0, {H}.0]",
        "    learner:", "      chi: 0.4", "      delta: 1.5" if room == "husky" else
        "      delta: 0.9", "      alpha: 0.3", "      gamma: 0.9", "      lam: 0.8",
        "      epsilon_start: 0.4", "      epsilon_end: 0.05",
        f"      epsilon_decay_trials: {20 if room == 'husky' else 40}",
        *(f"      {k}: {json.dumps(v)}" for k, v in (learner or {}).items()),
        "    run:", "      trials: 1000", f"      max_steps: {25 if room == 'husky' else 150}",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


ROOM_TASK = room_task("husky")  # the full-size Husky's room, as test_wheeled runs it
WALL = ROOMS["husky"].walls[0]
STARTS = ROOMS["husky"].starts


def shortest_path(room: str, start: tuple[float, float]) -> int:
    """Fewest compass moves of one cell from a start cell centre to the goal, by breadth-first
    search on the cell centres, a move crossing no wall (segment against rectangle)."""
    r = ROOMS[room]
    W, H = r.cells

    def crosses(a: tuple[float, float], b: tuple[float, float]) -> bool:
        for x0, y0, x1, y1 in r.walls:
            lo_x, hi_x = min(a[0], b[0]), max(a[0], b[0])
            lo_y, hi_y = min(a[1], b[1]), max(a[1], b[1])
            if lo_x <= x1 and hi_x >= x0 and lo_y <= y1 and hi_y >= y0:
                return True
        return False

    def in_goal(p: tuple[float, float]) -> bool:
        g = r.goal
        return g[0] <= p[0] <= g[2] and g[1] <= p[1] <= g[3]

    seen, q = {start}, deque([(start, 0)])
    while q:
        p, d = q.popleft()
        if in_goal(p):
            return d
        for dx, dy in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            n = (p[0] + dx, p[1] + dy)
            if 0 < n[0] < W and 0 < n[1] < H and n not in seen and not crosses(p, n):
                seen.add(n)
                q.append((n, d + 1))
    return -1


def compose(a: tuple[float, float, float], b: tuple[float, float, float]):
    """The planar pose a * b (x, y, yaw)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


def invert(a: tuple[float, float, float]):
    c, s = math.cos(a[2]), math.sin(a[2])
    return -c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]


class Husky:
    def __init__(self, room: Room, seed: int, accel: float) -> None:
        import pybullet as pb
        import pybullet_data

        self.pb, self.room, self.accel = pb, room, accel
        self.cid = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.cid)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.cid)
        pb.setTimeStep(DT, physicsClientId=self.cid)
        pb.loadURDF("plane.urdf", physicsClientId=self.cid)
        C = room.cell
        W, H = room.cells[0] * C, room.cells[1] * C
        self.walls = [self._box(*r) for r in ((-0.2, -0.2, W + 0.2, 0.0), (-0.2, H, W + 0.2,
                      H + 0.2), (-0.2, 0.0, 0.0, H), (W, 0.0, W + 0.2, H),
                      *(tuple(v * C for v in w) for w in room.walls))]  # fmt: skip
        s = room.scale
        self.r, self.track = R * s, TRACK * s
        self.robot = pb.loadURDF("husky/husky.urdf", [C / 2, C / 2, 0.1 * s], globalScaling=s,
                                 physicsClientId=self.cid)  # fmt: skip
        self.force = 100.0 * s
        self.mount = 0.75 * s + 0.02  # the scanner above the chassis (0.13 m at 0.2): rays miss it
        self.starts = np.random.default_rng(seed)
        self.headings = np.random.default_rng([seed, 1])
        self.v = self.w = 0.0  # the wheels' ramped command
        self.home()

    def _box(self, x0, y0, x1, y1):
        pb = self.pb
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[(x1 - x0) / 2, (y1 - y0) / 2,
                                        0.5], physicsClientId=self.cid)  # fmt: skip
        return pb.createMultiBody(0, shape, -1, [(x0 + x1) / 2, (y0 + y1) / 2, 0.5],
                                  physicsClientId=self.cid)  # fmt: skip

    def home(self) -> tuple[float, float, float]:
        pb = self.pb
        cx, cy = self.room.starts[int(self.starts.integers(len(self.room.starts)))]
        yaw = float(self.headings.uniform(-math.pi, math.pi))
        x, y = cx * self.room.cell, cy * self.room.cell
        pb.resetBasePositionAndOrientation(self.robot, [x, y, 0.05 * self.room.scale],
                                           pb.getQuaternionFromEuler([0, 0, yaw]),
                                           physicsClientId=self.cid)  # fmt: skip
        pb.resetBaseVelocity(self.robot, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        self.v = self.w = 0.0
        self.wheels(0.0, 0.0)
        for _ in range(10):  # settle onto the plane
            pb.stepSimulation(physicsClientId=self.cid)
        return x, y, yaw

    def wheels(self, v: float, w: float) -> None:
        pb = self.pb
        for joints, speed in ((LEFT, (v - w * self.track / 2) / self.r),
                              (RIGHT, (v + w * self.track / 2) / self.r)):  # fmt: skip
            for j in joints:
                pb.setJointMotorControl2(self.robot, j, pb.VELOCITY_CONTROL,
                                         targetVelocity=speed, force=self.force,
                                         physicsClientId=self.cid)  # fmt: skip

    def step(self, v: float, w: float) -> bool:
        """One physics step towards the command (v, w), ramped at ``accel`` (m/s^2; the turn
        rate at accel / the half track); True if the robot touches a wall."""
        pb = self.pb
        if self.accel > 0.0:
            dv, dw = self.accel * DT, self.accel * DT / (self.track / 2)
            self.v += min(max(v - self.v, -dv), dv)
            self.w += min(max(w - self.w, -dw), dw)
        else:
            self.v, self.w = v, w
        self.wheels(self.v, self.w)
        pb.stepSimulation(physicsClientId=self.cid)
        return any(pb.getContactPoints(self.robot, wl, physicsClientId=self.cid)
                   for wl in self.walls)  # fmt: skip

    def truth(self) -> tuple[float, float, float]:
        p, q = self.pb.getBasePositionAndOrientation(self.robot, physicsClientId=self.cid)
        return p[0], p[1], self.pb.getEulerFromQuaternion(q)[2]

    def velocity(self) -> tuple[float, float]:
        """Forward speed (m/s) and turn rate (rad/s) in the base's frame."""
        v, w = self.pb.getBaseVelocity(self.robot, physicsClientId=self.cid)
        yaw = self.truth()[2]
        return v[0] * math.cos(yaw) + v[1] * math.sin(yaw), w[2]

    def scan(self, n: int, rng: np.random.Generator, noise: float) -> list[float]:
        """``n`` beams from angle -pi in the base's frame: ranges (m), +inf for no return."""
        x, y, yaw = self.truth()
        a = yaw - math.pi + np.arange(n) * (2 * math.pi / n)
        z = self.mount
        froms = [[x, y, z]] * n
        tos = np.stack([x + RANGE_MAX * np.cos(a), y + RANGE_MAX * np.sin(a), np.full(n, z)], 1)
        hits = self.pb.rayTestBatch(froms, tos.tolist(), physicsClientId=self.cid)
        d = np.array([h[2] * RANGE_MAX if h[0] >= 0 else np.inf for h in hits])
        d = d + rng.normal(0.0, noise, n) if noise > 0 else d
        d[(d < RANGE_MIN) | (d > RANGE_MAX)] = np.inf
        return d.tolist()


class Odometry:
    """Wheel odometry: the base's motion between samples, integrated with slip, in a frame whose
    origin is the map's (``origin`` None) or where the robot first stood (a real base's odom,
    not the map's)."""

    def __init__(self, truth: tuple[float, float, float], slip: float, seed: int,
                 origin: tuple[float, float, float] | None) -> None:  # fmt: skip
        self.pose = truth if origin is None else compose(invert(origin), truth)
        self.last = truth
        self.slip, self.rng = slip, np.random.default_rng([seed, 2])

    def update(self, truth: tuple[float, float, float], teleport: bool = False) -> None:
        d = compose(invert(self.last), truth)  # the motion in the base's frame
        if not teleport and self.slip > 0:
            e = self.rng.normal(0.0, self.slip, 2)
            d = (d[0] * (1 + e[0]), d[1] * (1 + e[0]), d[2] * (1 + e[1]))
        self.pose = compose(self.pose, d)
        self.last = truth

    def shift(self, dx: float, dy: float) -> None:
        """A slip event: the odometry jumps by (dx, dy) in its frame, the robot does not."""
        self.pose = (self.pose[0] + dx, self.pose[1] + dy, self.pose[2])


def main() -> None:
    import rclpy
    from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
    from nav_msgs.msg import Odometry as OdometryMsg
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import LaserScan
    from std_srvs.srv import Trigger

    from tdavq_ros.nodes import ros_io

    ap = argparse.ArgumentParser()
    ap.add_argument("--room", choices=sorted(ROOMS), default="husky")
    ap.add_argument("--rtf", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stats", default="")
    ap.add_argument("--accel", type=float, default=0.0, help="m/s^2 (0: the motors at once)")
    ap.add_argument("--odom-hz", type=float, default=50.0)
    ap.add_argument("--slip", type=float, default=0.0)
    ap.add_argument(
        "--odom-origin",
        action="store_true",
        help="the odom frame where the robot first stood (default: the map's)",
    )
    ap.add_argument("--laser-hz", type=float, default=0.0)
    ap.add_argument("--beams", type=int, default=360)
    ap.add_argument("--laser-noise", type=float, default=0.01)
    ap.add_argument("--amcl", action="store_true")
    ap.add_argument("--amcl-start", type=float, default=0.0, help="s of sim time")
    ap.add_argument("--amcl-lag", type=float, default=0.1)
    ap.add_argument("--amcl-noise", type=float, default=0.02)
    ap.add_argument("--amcl-jump", type=float, default=0.0)
    ap.add_argument("--amcl-jump-every", type=int, default=0)
    args = ap.parse_args()
    room = ROOMS[args.room]
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node("wheeled_driver")
    husky = Husky(room, args.seed, args.accel)
    odo = Odometry(husky.truth(), args.slip, args.seed, husky.truth() if args.odom_origin else None)
    noise = np.random.default_rng([args.seed, 3])
    stats = {"commands": 0, "with_linear_y": 0, "with_angular_z": 0, "steps": 0,
             "contact_steps": 0, "contacts": 0, "resets": 0, "sim_s": 0.0, "scans": 0,
             "amcl_poses": 0, "amcl_up": None, "first_move": None, "jumps": 0,
             "amcl_up_wall": None, "first_move_wall": None,
             "starts": [list(husky.truth())], "contact_log": []}  # fmt: skip
    t = [1.0]  # sim time
    cmd = {"v": 0.0, "w": 0.0, "t": -1e9}
    state = {"contact": False, "next_odom": 1.0, "next_scan": 1.0, "amcl_at": None,
             "updates": 0, "bias": (0.0, 0.0)}  # fmt: skip
    amcl_queue: deque = deque()  # (send time, message) in order
    t0 = time.monotonic()
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    odom_pub = node.create_publisher(OdometryMsg, "/odom", ros_io.SENSOR_QOS)
    scan_pub = node.create_publisher(LaserScan, "/scan", ros_io.SENSOR_QOS)
    amcl_pub = node.create_publisher(PoseWithCovarianceStamped, "/amcl_pose", ros_io.LATCHED_QOS)
    clock, odom = Clock(), OdometryMsg()
    odom.header.frame_id, odom.child_frame_id = "odom", "base_link"

    def on_cmd(m: Twist) -> None:
        stats["commands"] += 1
        stats["with_linear_y"] += m.linear.y != 0.0
        stats["with_angular_z"] += m.angular.z != 0.0
        if stats["first_move"] is None and (m.linear.x or m.angular.z):
            stats["first_move"], stats["first_move_wall"] = t[0], time.monotonic() - t0
        cmd.update(v=m.linear.x, w=m.angular.z, t=t[0])

    def on_home(req, resp):
        before = husky.truth()
        x, y, yaw = husky.home()
        # a homing routine drives there: the odometry follows (the map-odom offset is kept)
        odo.last = before
        odo.update(husky.truth(), teleport=True)
        stats["resets"] += 1
        stats["starts"].append([x, y, yaw])
        cmd.update(v=0.0, w=0.0, t=-1e9)
        resp.success, resp.message = True, f"home at ({x:.2f}, {y:.2f})"
        return resp

    def amcl_estimate(stamp: float) -> PoseWithCovarianceStamped:
        x, y, yaw = husky.truth()
        n = noise.normal(0.0, args.amcl_noise, 3) if args.amcl_noise > 0 else np.zeros(3)
        bx, by = state["bias"]
        m = PoseWithCovarianceStamped()
        m.header.frame_id = "map"
        ros_io.set_stamp(m.header.stamp, stamp)
        p = m.pose.pose
        p.position.x, p.position.y = x + n[0] + bx, y + n[1] + by
        a = yaw + 0.5 * n[2]
        p.orientation.z, p.orientation.w = math.sin(0.5 * a), math.cos(0.5 * a)
        var = max(args.amcl_noise, 0.005) ** 2
        cov = [0.0] * 36
        cov[0] = cov[7] = var
        cov[35] = (0.5 * max(args.amcl_noise, 0.005)) ** 2
        m.pose.covariance = cov
        return m

    def localiser(now: float) -> None:
        """nav2_amcl: a pose when it comes up, then after update_min_d or update_min_a of
        odometry motion, at a scan's time; sent amcl_lag later."""
        if now < 1.0 + args.amcl_start:
            return
        o = odo.pose
        at = state["amcl_at"]
        if at is not None:
            d = compose(invert(at), o)
            yaw = (d[2] + math.pi) % (2 * math.pi) - math.pi
            if math.hypot(d[0], d[1]) < UPDATE_MIN_D and abs(yaw) < UPDATE_MIN_A:
                return
        state["amcl_at"] = o
        state["updates"] += 1
        k = args.amcl_jump_every
        if k and args.amcl_jump > 0 and state["updates"] % k in (0, 1):
            off = state["updates"] % k == 0  # off by amcl_jump for one update, then right
            state["bias"] = (args.amcl_jump, 0.0) if off else (0.0, 0.0)
            stats["jumps"] += 1
        amcl_queue.append((now + args.amcl_lag, amcl_estimate(now)))

    def tick() -> None:
        if t[0] - cmd["t"] > 0.5 and (cmd["v"] or cmd["w"]):
            cmd.update(v=0.0, w=0.0)
        touching = husky.step(cmd["v"], cmd["w"])
        stats["contact_steps"] += touching
        if touching and not state["contact"]:
            stats["contacts"] += 1
            # when, where and on what command each contact began, and for how many steps
            stats["contact_log"].append([t[0], *husky.truth(), cmd["v"], cmd["w"], 0])
        if touching:
            stats["contact_log"][-1][-1] += 1
        state["contact"] = touching
        stats["steps"] += 1
        t[0] += DT
        now = t[0]
        ros_io.set_stamp(clock.clock, now)
        clock_pub.publish(clock)
        odom_due = now >= state["next_odom"] - 1e-9
        if odom_due:
            state["next_odom"] += 1.0 / args.odom_hz
            odo.update(husky.truth())
            ros_io.set_stamp(odom.header.stamp, now)
            pp = odom.pose.pose
            x, y, yaw = odo.pose
            pp.position.x, pp.position.y = x, y
            pp.orientation.z, pp.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = husky.velocity()
            odom_pub.publish(odom)
        if args.laser_hz > 0 and now >= state["next_scan"] - 1e-9:
            state["next_scan"] += 1.0 / args.laser_hz
            s = LaserScan()
            s.header.frame_id = "base_scan"
            ros_io.set_stamp(s.header.stamp, now)
            s.angle_min, s.angle_increment = -math.pi, 2 * math.pi / args.beams
            s.angle_max = s.angle_min + s.angle_increment * (args.beams - 1)
            s.range_min, s.range_max = RANGE_MIN, RANGE_MAX
            s.scan_time, s.time_increment = 1.0 / args.laser_hz, 0.0
            s.ranges = husky.scan(args.beams, noise, args.laser_noise)
            scan_pub.publish(s)
            stats["scans"] += 1
            if args.amcl:
                localiser(now)
        elif args.amcl and args.laser_hz <= 0 and odom_due:  # no laser: at the odometry's rate
            localiser(now)
        while amcl_queue and amcl_queue[0][0] <= now + 1e-9:
            amcl_pub.publish(amcl_queue.popleft()[1])
            stats["amcl_poses"] += 1
            if stats["amcl_up"] is None:
                stats["amcl_up"], stats["amcl_up_wall"] = now, time.monotonic() - t0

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
