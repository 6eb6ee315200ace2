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

import itertools
import math
import time
from array import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from tdavq_ros.bags.layouts import TRIAL_FIELDS
from tdavq_ros.core import schema

SENSOR_QOS = qos_profile_sensor_data


def sensor_qos(depth: int) -> QoSProfile:
    """Sensor data QoS (best effort, keep last) with its own queue depth."""
    return QoSProfile(
        depth=depth,
        reliability=qos_profile_sensor_data.reliability,
        history=HistoryPolicy.KEEP_LAST,
        durability=qos_profile_sensor_data.durability,
    )


COMMAND_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
LATCHED_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)
#: A record that a late subscriber gets whole (the sim's ~/starts): reliable, transient local.
HISTORY_QOS = QoSProfile(
    depth=10000,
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


def set_stamp(t: Any, s: float) -> None:
    """Write ``s`` seconds into a builtin_interfaces/Time in place (no new message)."""
    ns = round(s * 1e9)
    t.sec, t.nanosec = int(ns // 1_000_000_000), int(ns % 1_000_000_000)


def row_msg(label: str, values: list[float]) -> Float64MultiArray:
    """One labelled row of numbers (``~/trial``, ``~/decision``)."""
    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    m.data = array("d", values)  # an array('d') is taken as it is; a list is checked item by item
    return m


def table_msg(label: str, rows: list[list[float]]) -> Float64MultiArray:
    """Rows of numbers, one row per event: ``layout.dim = [("rows", m), (label, columns)]``."""
    m = Float64MultiArray()
    n, c = len(rows), len(rows[0]) if rows else len(label.split(","))
    m.layout.dim = [
        MultiArrayDimension(label="rows", size=n, stride=n * c),
        MultiArrayDimension(label=label, size=c, stride=c),
    ]
    m.data = array("d", itertools.chain.from_iterable(rows))
    return m


class Batcher:
    """Rows published together (``table_msg``) when ``every`` wall seconds have passed since the
    last publish or ``most`` rows wait, and on ``flush``: one message instead of many keeps the
    control path short."""

    def __init__(self, pub: Any, label: str, every: float = 0.25, most: int = 200) -> None:
        self.pub, self.label, self.every, self.most = pub, label, every, most
        self.rows: list[list[float]] = []
        self._clock = time.monotonic
        self._last = self._clock()

    def add(self, row: list[float]) -> None:
        self.rows.append(row)
        if len(self.rows) >= self.most or self._clock() - self._last >= self.every:
            self.flush()

    def flush(self) -> None:
        self._last = self._clock()
        if self.rows:
            self.pub.publish(table_msg(self.label, self.rows))
            self.rows = []


def trial_msg(values: list[float]) -> Float64MultiArray:
    return row_msg(TRIAL_FIELDS, values)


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
    m.data = array("d", np.ascontiguousarray(rows, dtype=float).tobytes())
    return m


BIG_FLOAT = 1e12  # the open end of a one-sided range, for ROS (ranges there are closed)
BIG_INT = 2**62


def descriptor(
    name: str,
    description: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    read_only: bool = False,
    constraints: str = "",
) -> ParameterDescriptor:
    """A descriptor with a description and, for numbers, a closed range when a bound is given;
    ``read_only``: fixed once declared (``ros2 param set`` is refused with the reason)."""
    d = ParameterDescriptor(
        name=name, description=description, read_only=read_only, additional_constraints=constraints
    )
    if (lo is not None or hi is not None) and not isinstance(value, bool):
        if isinstance(value, int):
            lo_i = math.ceil(lo) if lo is not None else -BIG_INT
            hi_i = math.floor(hi) if hi is not None else BIG_INT
            d.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=0)]
        elif isinstance(value, float):
            lo_f = float(lo) if lo is not None else -BIG_FLOAT
            hi_f = float(hi) if hi is not None else BIG_FLOAT
            d.floating_point_range = [FloatingPointRange(from_value=lo_f, to_value=hi_f, step=0.0)]
    return d


def ros_value(v: Any) -> Any:
    """A setting's value as a ROS parameter holds it (lists, not tuples)."""
    return list(v) if isinstance(v, tuple) else v


def setting_value(v: Any) -> Any:
    """A ROS parameter's value as a setting takes it (arrays as lists)."""
    return list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v


def declare_settings(
    node: Any, cls: Any, prefix: str = "", defaults: Any = None, skip: tuple[str, ...] = ()
) -> list[str]:
    """Declare every parameter of a settings dataclass (``core.schema``) on ``node``: the
    description and accepted values from its one declaration, read-only unless it may change at
    run time; ``defaults`` (a task file's values, by full name) replace the declared defaults.
    Returns the names declared."""
    defaults = defaults or {}
    names = []
    for name, (f, spec) in schema.params(cls).items():
        if name in skip:
            continue
        key = prefix + name
        value = ros_value(defaults.get(key, f.default))
        d = descriptor(key, spec.doc, value, spec.lo, spec.hi, not spec.runtime, spec.range_text())
        k = schema.kind(f)
        if k == "floats":  # typed even when empty (an empty list has no type for ROS)
            d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            value = [float(x) for x in value] if isinstance(value, list) else value
        elif k == "strs":
            d.type = ParameterType.PARAMETER_STRING_ARRAY
        node.declare_parameter(key, value, d)
        names.append(key)
    return names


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


def make_executor(kind: str, context: Any = None) -> Any:
    """``events``: rclpy's EventsExecutor (dispatch in C++; Jazzy backport, rclpy >= 7.1.4);
    ``single``: rclpy's SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


class Exit:
    """How a node's spin ends: ``request(code)`` from the node, or SIGINT / SIGTERM.

    A signal only sets a flag: a Python handler runs between any two bytecodes of the main
    thread, also inside a lock that thread holds (a Future's, the context's), so it must take
    none. A signal repeated more than ``FORCE_AFTER`` s after the first (the node did not stop)
    raises KeyboardInterrupt wherever the node is; one sooner is the same stop (a terminal's
    Ctrl-C reaches the demo's nodes and the demo forwards it too)."""

    FORCE_AFTER = 1.0

    def __init__(self) -> None:
        self.code: int | None = None
        self.signalled = 0.0  # monotonic time of the first signal, 0: none
        self.round: Any = None  # the Future the executor spins on now

    def request(self, code: int = 0) -> None:
        if self.code is None:
            self.code = code
        if self.round is not None and not self.round.done():
            self.round.set_result(None)  # wake the spin now, not at its next timeout

    def on_signal(self, *_: Any) -> None:
        now = time.monotonic()
        if self.signalled and now - self.signalled > self.FORCE_AFTER:
            raise KeyboardInterrupt
        self.signalled = self.signalled or now

    @property
    def done(self) -> bool:
        return self.code is not None or self.signalled > 0.0


def spin(ex: Any, exit: Exit, context: Any) -> None:
    """Spin until ``exit`` is done or the context shuts down. Always with a timeout: in the
    Jazzy wheel an untimed EventsExecutor wait busy-loops and serves no callback and no signal.
    Each round spins on a Future of its own: the SingleThreadedExecutor adds two done callbacks
    to the Future it is given on every call and never removes them (about 500 bytes a call on
    one long-lived Future, four calls a second)."""
    from rclpy.executors import ExternalShutdownException
    from rclpy.task import Future

    try:
        while context.ok() and not exit.done:
            exit.round = Future()
            ex.spin_until_future_complete(exit.round, timeout_sec=0.25)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def run_node(make: Any, label: str, args: list[str] | None = None, on_exit: Any = None) -> int:
    """Jazzy's main(): init, build the node (a bad parameter: message naming it, exit 2), spin
    it on the executor its ``executor`` parameter names until Ctrl-C, SIGTERM, or the node's
    ``request_exit(code)`` (the exit code), then ``on_exit(node)``, destroy, shut down."""
    import gc
    import signal
    import sys

    import rclpy

    # rclpy's own signal handler shuts the context down under whatever callback is running
    # (then "Failed to publish: publisher's context is invalid", or on the EventsExecutor a
    # pybind11 "Unable to convert call argument '0'"); ours ends the spin between callbacks and
    # the context is shut down after the node is destroyed.
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = Exit()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, stop.on_signal)
    try:
        node = make()
    except Exception as e:
        if isinstance(e, (ValueError, OSError)) or type(e).__name__ in _BAD_PARAMETER:
            print(f"{label}: invalid parameter: {e}", file=sys.stderr)
            rclpy.try_shutdown()
            return 2
        raise
    node.request_exit = stop.request
    # Everything made so far (modules, the node, its session) lives as long as the process: out
    # of the collector's sight, a full collection no longer walks it. One took 17 ms at 1 kHz,
    # 18 ticks missed at once, three seconds into a run.
    gc.collect()
    gc.freeze()
    ex = make_executor(node.get_parameter("executor").value, node.context)
    ex.add_node(node)
    code = 0
    try:
        spin(ex, stop, node.context)
    except SystemExit as e:  # a callback's last word
        code = int(e.code or 0)
    finally:
        if stop.code is not None:
            code = int(stop.code)
        if on_exit is not None:
            try:
                on_exit(node)
            except Exception as e:  # never lose the shutdown to a failing last word
                print(f"{label}: on exit: {e}", file=sys.stderr)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return code
