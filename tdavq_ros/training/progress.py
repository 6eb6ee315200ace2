"""A one-line progress display on stderr for long work (training, experiments, demos)."""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


class Progress:
    """Redrawn in place on a terminal; a line every 10 s or more when piped to a file."""

    def __init__(
        self, total: int, label: str = "", stream: TextIO | None = None, every_s: float = 0.5
    ) -> None:
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every = every_s if self.tty else max(every_s, 10.0)
        self.t0 = self.last = time.monotonic()

    def update(self, done: int, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < self.every:
            return
        self.last = now
        frac = done / self.total if self.total else 1.0
        width = 24
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta = (now - self.t0) / frac * (1 - frac) if frac > 0 else float("nan")
        line = f"{self.label} [{bar}] {done}/{self.total} {text} eta {fmt_s(eta)}"
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(100))
            if force and done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    return f"{int(s // 60)}m{int(s % 60):02d}s" if s >= 60 else f"{s:.0f}s"
