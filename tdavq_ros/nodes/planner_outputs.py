"""What the planner publishes: commands, the trial rows, the codebook (snapshot and markers)
and ``/diagnostics`` (from the online session's statuses). ``PlannerOutputs`` holds the
publishers; the node makes one at configure."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Twist, TwistStamped
from std_msgs.msg import ColorRGBA, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from tdavq_ros.bags.layouts import DECISION_FIELDS
from tdavq_ros.nodes import ros_io
from tdavq_ros.training.motion import OUTCOMES
from tdavq_ros.training.online_status import Status

_COLOURS = [
    (0.55, 0.83, 0.78),
    (0.99, 0.71, 0.38),
    (0.75, 0.73, 0.85),
    (0.98, 0.50, 0.45),
    (0.50, 0.69, 0.83),
    (0.70, 0.87, 0.41),
    (0.99, 0.80, 0.90),
    (0.85, 0.85, 0.85),
]


def codebook_markers(
    cw: np.ndarray,
    q: np.ndarray,
    directions: Sequence[tuple[float, float]],
    frame: str,
    stamp: Any,
    size: float,
) -> MarkerArray:
    """DELETEALL, then codewords coloured by greedy action and greedy-direction arrows."""
    clear = Marker(action=Marker.DELETEALL)
    clear.header.frame_id = frame
    pts = Marker(ns="codewords", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD)
    arrows = Marker(ns="greedy", id=1, type=Marker.LINE_LIST, action=Marker.ADD)
    for m in (pts, arrows):
        m.header.frame_id, m.header.stamp = frame, stamp
        m.pose.orientation.w = 1.0
    pts.scale.x = pts.scale.y = pts.scale.z = size
    arrows.scale.x = size / 4
    arrows.color = ColorRGBA(r=0.1, g=0.1, b=0.1, a=1.0)
    greedy = q.argmax(axis=1) if len(q) else []
    for c, g in zip(cw, greedy):
        x, y = float(c[0]), float(c[1])
        pts.points.append(Point(x=x, y=y))
        r, gg, b = _COLOURS[int(g) % len(_COLOURS)]
        pts.colors.append(ColorRGBA(r=r, g=gg, b=b, a=1.0))
        dx, dy = directions[int(g)]
        arrows.points += [Point(x=x, y=y), Point(x=x + dx * 2 * size, y=y + dy * 2 * size)]
    return MarkerArray(markers=[clear, pts, arrows])


def diagnostic_array(statuses: Sequence[Status], stamp: Any) -> DiagnosticArray:
    """The session's statuses as ``/diagnostics``, named ``tdavq_planner: <name>``."""
    out = DiagnosticArray(
        status=[
            DiagnosticStatus(
                name=f"tdavq_planner: {st.name}",
                hardware_id="tdavq",
                level=bytes([st.level]),
                message=st.message,
                values=[KeyValue(key=k, value=str(v)) for k, v in st.values.items()],
            )
            for st in statuses
        ]
    )
    out.header.stamp = stamp
    return out


class PlannerOutputs:
    """The planner's publishers (``cmd_vel`` a lifecycle publisher: silent while inactive)."""

    def __init__(self, node: Any, stamped: bool, cmd_frame: str, frame_id: str) -> None:
        """``cmd_frame``: the commands' frame (frame_id, or a differential base's own);
        ``frame_id``: the poses' (the codebook's markers)."""
        self.node, self.stamped, self.frame_id = node, stamped, frame_id
        quiet = ros_io.quiet_pub
        self.cmd = node.create_lifecycle_publisher(
            TwistStamped if stamped else Twist,
            "cmd_vel",
            ros_io.COMMAND_QOS,
            event_callbacks=ros_io.warn_only_pub(node.get_logger(), "cmd_vel"),
        )
        self.trials = node.create_publisher(
            Float64MultiArray, "~/trial", ros_io.LOCKSTEP_QOS, event_callbacks=quiet()
        )
        self.snapshot = node.create_publisher(
            Float64MultiArray, "~/snapshot", ros_io.LATCHED_QOS, event_callbacks=quiet()
        )
        self.markers = node.create_publisher(
            MarkerArray, "~/codebook", ros_io.LATCHED_QOS, event_callbacks=quiet()
        )
        self.diagnostics = node.create_publisher(
            DiagnosticArray, "/diagnostics", 10, event_callbacks=quiet()
        )
        self.decisions = node.create_publisher(
            Float64MultiArray, "~/decision", ros_io.LOCKSTEP_QOS, event_callbacks=quiet()
        )
        self.decision_rows = ros_io.Batcher(self.decisions, DECISION_FIELDS)
        self._cmd = TwistStamped() if stamped else Twist()  # filled in and sent each tick
        self.stale: tuple[Any, Any] | None = None  # (agent, task) whose markers are unsent
        if stamped:
            self._cmd.header.frame_id = cmd_frame
        self.entities = [self.cmd, self.trials, self.snapshot, self.markers, self.diagnostics,
                         self.decisions]  # fmt: skip

    def command(self, v: tuple[float, float, float], stamp: float) -> None:
        """``(linear.x, linear.y, angular.z)`` in m/s and rad/s, in the commands' frame."""
        msg = self._cmd
        if self.stamped:
            ros_io.set_stamp(msg.header.stamp, stamp)
            tw = msg.twist
        else:
            tw = msg
        tw.linear.x, tw.linear.y, tw.angular.z = float(v[0]), float(v[1]), float(v[2])
        self.cmd.publish(msg)

    def decision(self, d: Any) -> None:
        """An ended move: ``[t_start, t_end, action, outcome, progress, trial, turn_time]``
        (outcome: its index in ``motion.OUTCOMES``: 0 reached, 1 blocked, 2 timed out, 3 turn
        blocked, 4 obstacle, 5 relocalized)."""
        code = OUTCOMES.index(d.outcome)
        self.decision_rows.add(
            [d.t_start, d.t_end, d.action, code, d.progress, d.trial, d.turn_time]
        )

    def trial(self, r: Any) -> None:
        self.decision_rows.flush()  # a trial's decisions reach a bag before its row
        values = [r.trial, r.steps, r.ret, float(r.success), r.cells, r.epsilon]
        self.trials.publish(ros_io.trial_msg(values))

    def codebook(self, agent: Any, task: Any) -> None:
        """``~/snapshot`` (cheap: one array) and, when someone subscribes, ``~/codebook``: its
        markers, a Point object per codeword built in Python, took 1.2 ms at 100 codewords
        and 3 ms at 500, on the tick that ended a trial; unsubscribed, they are left stale
        and ``catch_up`` (the 1 Hz diagnostics timer) sends them to a subscriber who joins."""
        self.snapshot.publish(ros_io.snapshot_msg(agent.codewords, agent.q, agent.config.scale))
        self.stale = (agent, task)
        self.catch_up()

    def catch_up(self) -> None:
        """Publish the codebook's markers if they are stale and someone subscribes."""
        if self.stale is None or not self.markers.get_subscription_count():
            return
        (agent, task), self.stale = self.stale, None
        p = task.params
        stamp = self.node.get_clock().now().to_msg()
        size = 0.3 * p.step * p.unit
        self.markers.publish(
            codebook_markers(agent.codewords, agent.q, task.directions, self.frame_id, stamp, size)
        )

    def status(self, statuses: Sequence[Status]) -> None:
        self.diagnostics.publish(diagnostic_array(statuses, self.node.get_clock().now().to_msg()))
