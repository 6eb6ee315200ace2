"""Layouts of the analysis topics, shared by the planner (writing) and the analysis (reading).

No ROS import: messages read back from a bag by ``rosbags`` have the same field names.
"""

from __future__ import annotations

from typing import Any

import numpy as np

TRIAL_FIELDS = "trial,steps,return,success,cells,epsilon"
#: ~/decision: rows of ended moves (``layout.dim = [("rows", m), (DECISION_FIELDS, 7)]``),
#: published a few times a second; outcome 0 reached, 1 blocked, 2 timed out, 3 a turn in
#: place blocked, 4 an obstacle the scan showed, 5 ended by a localiser's jump (no learner step);
#: turn_time: s the move turned in place
DECISION_FIELDS = "t_start,t_end,action,outcome,progress,trial,turn_time"
#: the layout before turn_time (bags recorded until 2026-12-23): read with turn_time 0
DECISION_FIELDS_6 = "t_start,t_end,action,outcome,progress,trial"


def decision_rows(msg: Any) -> list[list[float]]:
    """The rows of a ``~/decision`` message of either layout, as 7 columns."""
    rows = table_rows(msg, DECISION_FIELDS)
    return rows or [[*r, 0.0] for r in table_rows(msg, DECISION_FIELDS_6)]


def table_rows(msg: Any, label: str) -> list[list[float]]:
    """The rows of a table message (``ros_io.table_msg``) whose columns are ``label``; [] for
    any other message."""
    dims = msg.layout.dim
    if len(dims) != 2 or dims[1].label != label:
        return []
    n, c = int(dims[0].size), int(dims[1].size)
    return np.asarray(msg.data, dtype=float).reshape(n, c).tolist()


def snapshot_from_msg(msg: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(codewords, q, scale) from a ~/snapshot message (the inverse of ros_io.snapshot_msg)."""
    n, c = int(msg.layout.dim[0].size), int(msg.layout.dim[1].size)
    fields = dict(kv.split("=", 1) for kv in msg.layout.dim[1].label.split(":", 1)[1].split(";"))
    dim = int(fields["dim"])
    scale = (
        np.array([float(v) for v in fields["scale"].split(",")])
        if "scale" in fields
        else np.ones(dim)
    )  # snapshots written before the scale was added
    rows = np.asarray(msg.data, dtype=float).reshape(n, c)
    return rows[:, :dim], rows[:, dim:], scale
