"""What the planner shows people and bags: codebook markers and ``/diagnostics`` statuses.

Message builders only (no node state): the planner passes what it measured.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
FAULT_HOLD_S = 30.0  # a failing callback shows at ERROR this long after it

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


def diagnostics(node: Any) -> DiagnosticArray:
    """The planner's statuses: control loop, learner, inputs, reset, checkpoint, faults."""
    a, tr, p = node.agent, node.trainer, node.p
    ticks = list(node.tick_times)
    periods = [b - x for x, b in itertools.pairwise(ticks)]
    rate = 1.0 / (sum(periods) / len(periods)) if periods else 0.0
    loop = status(
        "control loop",
        OK if not node.missed or node.lockstep else WARN,
        f"{rate:.1f} Hz",
        target_rate=p["control_rate"],
        achieved_rate=f"{rate:.2f}",
        ticks=node.ticks,
        missed_ticks=node.missed,
        latency_p50_ms=percentile_ms(node.latencies, 50),
        latency_p99_ms=percentile_ms(node.latencies, 99),
    )
    recent = tr.results[-100:]
    succ = sum(r.success for r in recent) / len(recent) if recent else 0.0
    learner = status(
        "learner",
        OK,
        f"trial {a.trial}, {a.n_cells} cells",
        trial=a.trial,
        cells=a.n_cells,
        epsilon=f"{a.epsilon:.3f}",
        state=tr.phase.value,
        success_last100=f"{succ:.3f}",
        done=tr.phase.value == "done",
    )
    silent = ", ".join(node.silent)
    inputs = status(
        "inputs",
        WARN if node.silent else OK,
        f"silent: {silent} (zero velocity)" if node.silent else "ok",
        **{f"rejected_{k}": v for k, v in node.gate.rejected.items()},
        silent=",".join(node.silent),
    )
    rs = node.resets
    if rs.error:
        level, msg = ERROR, f"{rs.error}; retrying (zero velocity)"
    elif rs.waiting_operator:
        level, msg = WARN, "waiting for a person: put the robot back, then call ~/continue"
    else:
        level, msg = OK, tr.phase.value
    reset = status(
        "reset",
        level,
        msg,
        mode=rs.mode,
        failed_attempts=rs.attempts,
        waiting_operator=rs.waiting_operator,
    )
    sv, lg = tr.saver, tr.log
    if sv.last_error:
        level, msg = ERROR, f"not written: {sv.last_error}"
    elif lg.last_error:
        level, msg = ERROR, f"trial log not written: {lg.last_error}"
    else:
        level, msg = OK, f"trial {sv.saved_trial}"
    ck = status(
        "checkpoint",
        level,
        msg,
        path=node.save_path,
        saved_trial=sv.saved_trial,
        failures=sv.failures,
        last_write_ms=f"{sv.last_write_s * 1e3:.2f}",
        last_error=sv.last_error,
        log_rows=lg.rows,
        log_failures=lg.failures,
    )
    recent_fault = time.monotonic() - node.last_fault_wall < FAULT_HOLD_S
    faults = status(
        "faults",
        ERROR if recent_fault else OK,
        node.last_fault if recent_fault else "none recently",
        callback_errors=node.faults,
        last_error=node.last_fault,
    )
    return DiagnosticArray(status=[loop, learner, inputs, reset, ck, faults])
