"""The ceilings of ``bench_ros.py``: plain rclpy nodes with nothing of the project in them.

    python bench/bare_nodes.py timer RATE SECONDS EXECUTOR   # TwistStamped on cmd_vel at RATE
    python bench/bare_nodes.py ping SECONDS EXECUTOR [clock] # prints round trips per second
    python bench/bare_nodes.py pong SECONDS EXECUTOR         # echoes ping on pong

Same message types and QoS as the planner's paths they bound: the timer publishes what the
planner's control tick does (geometry_msgs/TwistStamped, reliable, keep last 10, stamped with
the node's clock), the ping-pong carries PoseStamped one way and TwistStamped back, as the
lock-step sim and planner do (reliable, keep last 100); with ``clock`` the ping side also
publishes a rosgraph_msgs/Clock on ``/clock`` each round and the pong side runs on sim time
(``use_sim_time``), as in lock-step, where the sim sends the pose and ``/clock`` each period.
``EXECUTOR``: ``events`` (rclpy's EventsExecutor) or ``single`` (SingleThreadedExecutor).
"""

from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

COMMAND = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)  # fmt: skip
LOCKSTEP = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)  # fmt: skip


def _executor(kind: str):  # rclpy's executors share no public base to name here
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def _spin(ex, done: Future, seconds: float) -> None:
    end = time.monotonic() + seconds
    while not done.done() and (left := end - time.monotonic()) > 0:
        ex.spin_until_future_complete(done, timeout_sec=min(left, 0.25))


def timer(rate: float, seconds: float, kind: str) -> None:
    node = rclpy.create_node("bare_timer")
    pub = node.create_publisher(TwistStamped, "cmd_vel", COMMAND)
    msg = TwistStamped()
    clock = node.get_clock()

    def tick() -> None:
        msg.header.stamp = clock.now().to_msg()
        pub.publish(msg)

    node.create_timer(1.0 / rate, tick)
    ex = _executor(kind)
    ex.add_node(node)
    _spin(ex, Future(), seconds)


def ping(seconds: float, kind: str, clock: bool = False) -> None:
    node = rclpy.create_node("bare_ping")
    pub = node.create_publisher(PoseStamped, "ping", LOCKSTEP)
    clock_pub = node.create_publisher(Clock, "/clock", 10) if clock else None
    out, tick = PoseStamped(), Clock()
    count = [0]

    def send() -> None:
        if clock_pub is not None:
            tick.clock.nanosec = (count[0] % 1000) * 1000000
            tick.clock.sec = 1 + count[0] // 1000
            clock_pub.publish(tick)
        pub.publish(out)

    def back(_msg: TwistStamped) -> None:
        count[0] += 1
        send()

    node.create_subscription(TwistStamped, "pong", back, LOCKSTEP)
    ex = _executor(kind)
    ex.add_node(node)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() < 1 or node.count_publishers("pong") < 1:
        _spin(ex, Future(), 0.05)
        if time.monotonic() > deadline:
            print("nan", flush=True)
            return
    _spin(ex, Future(), 0.5)  # the pong side's own matching
    send()
    _spin(ex, Future(), 1.0)  # warm-up
    n0, t0 = count[0], time.monotonic()
    _spin(ex, Future(), seconds)
    print(f"{(count[0] - n0) / (time.monotonic() - t0):.1f}", flush=True)


def pong(seconds: float, kind: str, clock: bool = False) -> None:
    params = [Parameter("use_sim_time", value=True)] if clock else None
    node = rclpy.create_node("bare_pong", parameter_overrides=params)
    pub = node.create_publisher(TwistStamped, "pong", LOCKSTEP)
    out = TwistStamped()
    node.create_subscription(PoseStamped, "ping", lambda _m: pub.publish(out), LOCKSTEP)
    ex = _executor(kind)
    ex.add_node(node)
    _spin(ex, Future(), seconds)


def main() -> None:
    what, args = sys.argv[1], sys.argv[2:]
    # Python's own SIGINT handler (KeyboardInterrupt, caught below) instead of rclpy's, which
    # shuts the context down under a running timer
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        if what == "timer":
            timer(float(args[0]), float(args[1]), args[2])
        elif what == "ping":
            ping(float(args[0]), args[1], args[2:] == ["clock"])
        elif what == "pong":
            pong(float(args[0]), args[1], args[2:] == ["clock"])
        else:
            raise SystemExit(f"bare_nodes: unknown node {what!r} (timer, ping, pong)")
    except KeyboardInterrupt:  # bench_ros stops a node that outlived its run with SIGINT
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
