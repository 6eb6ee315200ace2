"""The per-trial log: one row per finished trial, appended as it happens, read back on resume.

A CSV file (``metrics.csv`` of a headless run, ``<checkpoint>.trials.csv`` beside the planner's
checkpoint) with the columns of ``FIELDS``. Every row is flushed when written, so a process killed
with SIGKILL loses nothing that was logged; on resume the log is cut back to the checkpoint's
trial count (a row written after the last checkpoint describes a trial whose learning was lost
with the process, and that trial will be run again).
"""

from __future__ import annotations

import csv
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

FIELDS = ("trial", "steps", "return", "success", "cells", "epsilon", "merged", "end")
#: How a trial ended: the task's goal, the step limit, or cut short (input lost, node paused).
ENDS = ("goal", "limit", "aborted")


@dataclass
class TrialResult:
    trial: int
    steps: int
    ret: float
    success: bool
    cells: int
    epsilon: float
    merged: int = 0  # cells removed by a merge right after this trial
    end: str = ""  # goal | limit | aborted ("" when not recorded)

    def row(self) -> dict[str, Any]:
        d = asdict(self)
        d["return"] = round(d.pop("ret"), 6)
        d["success"] = int(d["success"])
        d["epsilon"] = round(d["epsilon"], 6)
        return d


class TrialLog:
    """Append-only CSV of trial results; ``keep`` rows of an existing file are kept on open."""

    def __init__(self, path: str | os.PathLike[str], keep: int = 0) -> None:
        """Open ``path``; with ``keep`` > 0 its rows with trial <= keep are kept (a resumed
        run), otherwise a new log is started."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows = _read_rows(self.path) if keep and self.path.exists() else []
        rows = [r for r in rows if _int(r.get("trial")) <= keep]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)
        self.rows = len(rows)
        self.failures = 0  # rows that could not be written (disk full ...): counted, not raised
        self.last_error = ""
        self._f = open(self.path, "a", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=FIELDS)

    def append(self, r: TrialResult) -> None:
        """Write and flush a row; a failing disk is counted (``failures``), never raised: the
        learner must go on, and the checkpoint's ``log_rows`` says how far the log got."""
        try:
            self._w.writerow(r.row())
            self._f.flush()
        except OSError as e:
            self.failures += 1
            self.last_error = f"{type(e).__name__}: {e}"
            return
        self.last_error = ""
        self.rows += 1

    def sync(self) -> None:
        """Push the rows to the disk (fsync): survives a power cut, not only a crash."""
        if not self._f.closed:
            try:
                os.fsync(self._f.fileno())
            except OSError as e:
                self.failures += 1
                self.last_error = f"{type(e).__name__}: {e}"

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


def _int(v: Any) -> int:
    try:
        return int(float(v))
    except (TypeError, ValueError):
        return 1 << 62


def _read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    # a torn last line (killed mid-write) has missing columns: drop it
    return [r for r in rows if r.get("epsilon") not in (None, "")]


def read_metrics(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """A trial log -> its numeric columns as arrays (``end`` as strings)."""
    rows = _read_rows(Path(path))
    out: dict[str, np.ndarray] = {}
    for k in FIELDS:
        if k == "end":
            out[k] = np.array([r.get(k) or "" for r in rows])
        else:
            out[k] = np.array([float(r.get(k) or 0.0) for r in rows])
    return out
