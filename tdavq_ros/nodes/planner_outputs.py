"""What the planner shows people and bags: codebook markers and ``/diagnostics`` statuses.

Message builders only (no node state): the planner passes what it measured.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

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


def status(name: str, level: int, message: str, **values: Any) -> DiagnosticStatus:
    """One ``/diagnostics`` status of the planner, its key-values as strings."""
    return DiagnosticStatus(
        name=f"tdavq_planner: {name}",
        hardware_id="tdavq",
        level=level,
        message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )


def percentile_ms(samples: Sequence[float], q: float) -> str:
    lat = np.asarray(samples) * 1e3
    return f"{np.percentile(lat, q):.3f}" if len(lat) else "nan"
