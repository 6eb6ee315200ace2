"""Checkpoints written while learning goes on: atomically, off the control path, never fatal.

``Autosaver.save(learner, extra)`` copies the learner's arrays at once (a consistent snapshot;
tens of microseconds) and writes them with ``core.checkpoint.write`` (temporary file, fsync,
rename), either right away (``background=False``: headless runs, deterministic) or in a writer
thread (the planner: an fsync can take longer than a control period). A write that fails (disk
full, a folder that cannot be written) is logged and counted, and the previous checkpoint stays
as it was; the next save tries again. Only the newest pending snapshot is written: a slow disk
skips snapshots instead of queueing them.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tdavq_ros.core.checkpoint import snapshot, write


class Autosaver:
    def __init__(
        self,
        path: str | os.PathLike[str],
        background: bool = False,
        on_error: Callable[[str], None] | None = None,
        before_write: Callable[[], None] | None = None,
        saved_trial: int = -1,
    ) -> None:
        """``before_write`` runs just before each write (in the writer): the trial log's fsync;
        ``saved_trial``: the trial count of the checkpoint already at ``path`` (a resumed run)."""
        self.path = Path(path)
        self.background = background
        self.on_error = on_error
        self.before_write = before_write
        self.failures = 0  # writes that failed, in total
        self.last_error = ""  # "" after a write that succeeded
        self.written = 0
        self.last_write_s = 0.0  # duration of the last successful write
        self.saved_trial = saved_trial  # trial count of the newest checkpoint on disk
        self._pending: tuple[dict[str, Any], int] | None = None
        self._cv = threading.Condition()
        self._busy = False
        self._stop = False
        self._thread: threading.Thread | None = None
        if background:
            self._thread = threading.Thread(target=self._loop, name="tdavq-autosave", daemon=True)
            self._thread.start()

    def save(self, learner: Any, extra: dict[str, Any] | None = None) -> None:
        """Snapshot now; write now (foreground) or soon (background)."""
        arrays = snapshot(learner, extra)
        if not self.background:
            self._write(arrays, learner.trial)
            return
        with self._cv:
            self._pending = (arrays, learner.trial)
            self._cv.notify()

    @property
    def busy(self) -> bool:
        """A snapshot is waiting to be written or being written."""
        return self._pending is not None or self._busy

    def flush(self, timeout: float = 30.0) -> bool:
        """Wait until every snapshot taken so far is written (or failed); False on timeout."""
        if not self.background:
            return True
        end = time.monotonic() + timeout
        with self._cv:
            while self._pending is not None or self._busy:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def close(self, timeout: float = 30.0) -> None:
        self.flush(timeout)
        if self._thread is not None:
            with self._cv:
                self._stop = True
                self._cv.notify()
            self._thread.join(timeout)
            self._thread = None

    # -- the writer ------------------------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait()
                if self._pending is None:
                    return
                arrays, trial = self._pending
                self._pending = None
                self._busy = True
            try:
                self._write(arrays, trial)
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()

    def _write(self, arrays: dict[str, Any], trial: int) -> None:
        t0 = time.perf_counter()
        try:
            if self.before_write is not None:
                self.before_write()
            write(arrays, self.path)
        except Exception as e:  # OSError mostly; never let a save take the learner down
            self.failures += 1
            self.last_error = f"{type(e).__name__}: {e}"
            if self.on_error is not None:
                self.on_error(f"checkpoint {self.path} not written (trial {trial}): {e}")
            return
        self.last_write_s = time.perf_counter() - t0
        self.last_error = ""
        self.written += 1
        self.saved_trial = trial
