"""The ROS boundary: messages <-> numpy, parameter declaration, QoS. Used by the nodes only.

Layouts of the analysis topics (standard interfaces only; the PyPI ROS wheels cannot build
custom messages):

- ``~/trial`` (std_msgs/Float64MultiArray), one per finished trial:
  ``[trial, steps, return, success (0/1), cells, epsilon]``; ``layout.dim[0].label`` =
  ``"trial,steps,return,success,cells,epsilon"``.
- ``~/snapshot`` (std_msgs/Float64MultiArray), the codebook: ``layout.dim`` =
  ``[("cells", m), (<label>, dim + n_actions)]``; each row is a codeword in SI units followed by
  its Q values; ``layout.data_offset`` = 0. The label is ``"columns:dim=<d>;scale=<s1>,...,<sd>"``
  (the learner's per-dimension scale, so the Voronoi metric can be rebuilt).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from tdavq_ros.bags.layouts import TRIAL_FIELDS, snapshot_from_msg  # noqa: F401 (re-exported)

SENSOR_QOS = qos_profile_sensor_data
COMMAND_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
LATCHED_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
#: Lock-step streams must not drop anything: reliable, a deep queue.
LOCKSTEP_QOS = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)


def quiet_pub() -> PublisherEventCallbacks:
    """No QoS-event handlers: each one is an entity the executor polls on every spin, and a
    lock-step loop spins thousands of times a second. Used for outputs that nobody must match."""
    return PublisherEventCallbacks(use_default_callbacks=False)


def warn_only_sub(logger: Any, topic: str) -> SubscriptionEventCallbacks:
    """Only the incompatible-QoS warning (the one a user needs when a driver's QoS differs)."""

    def warn(event: Any) -> None:
        logger.warn(f"a publisher on '{topic}' offers incompatible QoS: no messages from it")

    return SubscriptionEventCallbacks(incompatible_qos=warn, use_default_callbacks=False)


def warn_only_pub(logger: Any, topic: str) -> PublisherEventCallbacks:
    def warn(event: Any) -> None:
        logger.warn(f"a subscriber on '{topic}' requests incompatible QoS: it gets nothing")

    return PublisherEventCallbacks(incompatible_qos=warn, use_default_callbacks=False)


def stamp_to_s(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def s_to_stamp(s: float) -> Time:
    ns = round(s * 1e9)  # round once, then split: 4.9999999999 s is 5 s, not 4 s
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def pose_xy(msg: Any) -> np.ndarray:
    p = msg.pose.position
    return np.array([p.x, p.y])


def odometry_xy(msg: Any) -> np.ndarray:
    """nav_msgs/Odometry: the pose part (in ``header.frame_id``, e.g. odom)."""
    p = msg.pose.pose.position
    return np.array([p.x, p.y])


def wrench_planar(msg: Any) -> np.ndarray:
    w = msg.wrench
    return np.array([w.force.x, w.force.y, w.torque.z])


def scan_ranges(msg: Any) -> np.ndarray:
    return np.asarray(msg.ranges, dtype=float)


def trial_msg(values: list[float]) -> Float64MultiArray:
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=TRIAL_FIELDS, size=len(values), stride=len(values))]
    m.data = [float(v) for v in values]
    return m


def snapshot_msg(codewords: np.ndarray, q: np.ndarray, scale: Any) -> Float64MultiArray:
    m = Float64MultiArray()
    dim = codewords.shape[1]
    c = dim + q.shape[1]
    n = len(codewords)
    rows = np.hstack([codewords, q]) if n else np.zeros((0, c))
    label = f"columns:dim={dim};scale={','.join(repr(float(v)) for v in scale)}"
    m.layout.dim = [
        MultiArrayDimension(label="cells", size=n, stride=n * c),
        MultiArrayDimension(label=label, size=c, stride=c),
    ]
    m.data = rows.ravel().tolist()
    return m


def descriptor(
    name: str,
    description: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    read_only: bool = False,
) -> ParameterDescriptor:
    """A descriptor with a description and, for numbers, a range when one is given;
    ``read_only``: fixed once declared (``ros2 param set`` is refused with the reason)."""
    d = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if lo is not None and hi is not None:
        if isinstance(value, bool):
            pass
        elif isinstance(value, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        elif isinstance(value, float):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)
            ]
    return d


def finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def destroy_entities(node: Any, entities: list[Any]) -> None:
    """Destroy a node's publishers (lifecycle ones too), subscriptions, services, clients and
    timers (a lifecycle node's ``on_cleanup``)."""
    from rclpy.client import Client
    from rclpy.lifecycle.publisher import LifecyclePublisher
    from rclpy.publisher import Publisher
    from rclpy.service import Service
    from rclpy.subscription import Subscription
    from rclpy.timer import Timer

    for e in entities:
        if isinstance(e, LifecyclePublisher):
            node.destroy_lifecycle_publisher(e)
        elif isinstance(e, Publisher):
            node.destroy_publisher(e)
        elif isinstance(e, Subscription):
            node.destroy_subscription(e)
        elif isinstance(e, Service):
            node.destroy_service(e)
        elif isinstance(e, Client):
            node.destroy_client(e)
        elif isinstance(e, Timer):
            node.destroy_timer(e)


#: What a node's constructor raises for a bad parameter (ours, and rclpy's range/type checks).
_BAD_PARAMETER = (
    "InvalidParameterValueException",
    "InvalidParameterTypeException",
    "ParameterException",
)


def run_node(make: Any, label: str, args: list[str] | None = None, on_exit: Any = None) -> int:
    """Jazzy's main(): init, build the node (a bad parameter: message naming it, exit 2),
    spin until Ctrl-C/SIGTERM/shutdown (SystemExit(code) from a callback ends it with code),
    then ``on_exit(node)``, destroy, shut down."""
    import signal
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    try:
        node = make()
    except Exception as e:
        if isinstance(e, (ValueError, OSError)) or type(e).__name__ in _BAD_PARAMETER:
            print(f"{label}: invalid parameter: {e}", file=sys.stderr)
            rclpy.try_shutdown()
            return 2
        raise
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())  # as Ctrl-C does
    code = 0
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as e:
        code = int(e.code or 0)
    finally:
        if on_exit is not None:
            try:
                on_exit(node)
            except Exception as e:  # never lose the shutdown to a failing last word
                print(f"{label}: on exit: {e}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
    return code
