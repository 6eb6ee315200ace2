"""What an online run reports: ``/diagnostics`` statuses as plain data, and the loop statistics.

A ``Status`` is one diagnostic status (name, level, message, key-values); the node turns each
into a ``diagnostic_msgs/DiagnosticStatus``. Levels are those of DiagnosticStatus.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

OK, WARN, ERROR = 0, 1, 2


def _nothing(*args: Any) -> None:
    pass


@dataclass
class Hooks:
    """How an online run talks to the node that holds it: its outputs (a finished trial, the
    codebook to publish, the budget reached, an ended move) and its log (``warn`` and ``error``
    may be throttled by the node). Each does nothing unless given."""

    trial: Callable[[Any], None] = _nothing
    codebook: Callable[[], None] = _nothing
    done: Callable[[], None] = _nothing
    decision: Callable[[Any], None] = _nothing
    info: Callable[[str], None] = _nothing
    warn: Callable[[str], None] = _nothing
    error: Callable[[str], None] = _nothing


def throttled(
    emit: Callable[[str], None], period: float, clock: Callable[[], float] = time.monotonic
) -> Callable[[str], None]:
    """``emit`` at most once per ``period`` seconds for each kind of message: messages that
    differ only in their numbers (a trial, an attempt, a time) are one kind. rclpy's own
    ``throttle_duration_sec`` keys on the call site, so a node that logs every message
    through one function would let a reset's error hide a failed checkpoint's for the whole
    period."""
    last: dict[str, float] = {}

    def log(message: str) -> None:
        kind = re.sub(r"\d+", "#", message)
        now = clock()
        if now - last.get(kind, -math.inf) >= period:
            if len(last) > 256:  # kinds are a code's few templates; a flood resets them
                last.clear()
            last[kind] = now
            emit(message)

    return log


class Status(NamedTuple):
    name: str
    level: int
    message: str
    values: dict[str, Any]


def percentiles_ms(samples: np.ndarray, qs: tuple[float, ...]) -> list[str]:
    """The ``qs`` percentiles of ``samples`` (s) in ms, as text ("nan" when there are none)."""
    if not len(samples):
        return ["nan"] * len(qs)
    return [f"{v:.3f}" for v in np.percentile(samples * 1e3, qs)]


class LoopStats:
    """Control ticks and observation-to-command latency, on the wall clock (the ROS clock in
    free-running sim time). A tick is missed when it was due and did not run: the ticks due
    by the elapsed time (one per period since the first tick after activation) minus the ticks
    run. So a timer that runs steadily at 0.8 of its rate misses a fifth of its ticks, although
    no single gap is long. Shown per ``/diagnostics`` window (since the last ``status``) and in
    total; WARN above ``WARN_MISSED`` of a window's ticks, ERROR above ``ERROR_MISSED``.
    Lock-step ticks follow the sim, so none is ever missed."""

    WARN_MISSED, ERROR_MISSED = 0.01, 0.10

    def __init__(self, lockstep: bool, window: int = 2000, clock: Any = time.perf_counter):
        self.lockstep, self.clock = lockstep, clock
        # the last ``window`` latencies (s), a ring: a deque's conversion to an array for the
        # percentiles cost 0.2 ms a time at 2000 samples, on the executor's thread
        self.latencies = np.zeros(window)
        self.n_latencies = 0
        percentiles_ms(self.latencies, (50, 99))  # numpy's first percentile imports its
        # machinery (40 ms): here, at configure, not at the first /diagnostics of a running loop
        self.ticks = 0
        self.last_input = 0.0
        self.clock_stopped = False  # free-running sim time: /clock has not moved
        self.origin: float | None = None  # the first tick since activation
        self.run_since = 0  # ticks run since then
        self.missed_before = 0  # missed before the last activation
        self.last_tick = 0.0
        self.window: tuple[float, int] | None = None  # (start, ticks run by then)

    def pause(self, now: float | None = None) -> None:
        """Deactivation: the ticks missed by ``now`` (default: the clock's now) are kept in the
        total, and none falls due until the first tick after the next activation."""
        self.missed_before = self.missed(now)
        self.origin, self.run_since, self.window = None, 0, None

    def restart(self) -> None:
        """Activation: ticks fall due again from the next one (nothing is due while inactive;
        a loop that was not paused keeps what it missed by its last tick)."""
        if self.origin is not None:
            self.pause(self.last_tick)

    def tick(self, period: float) -> None:
        w = self.clock()
        if self.origin is None:
            self.origin, self.period = w, period
            self.window = (w, 0)
        self.period = period
        self.run_since += 1
        self.ticks += 1
        self.last_tick = w

    def due(self, now: float) -> int:
        """Ticks due since activation by ``now``: the first one at the origin, tick k once half
        a period past its time (a tick in flight is not missed)."""
        if self.origin is None:
            return 0
        return 1 + max(0, math.floor((now - self.origin) / self.period - 0.5))

    def missed(self, now: float | None = None) -> int:
        """Ticks missed in total (due and not run)."""
        if self.lockstep or self.origin is None:
            return self.missed_before
        now = self.clock() if now is None else now
        return self.missed_before + max(0, self.due(now) - self.run_since)

    def heard(self) -> None:
        """An input was accepted (latency is measured from the last one)."""
        self.last_input = self.clock()

    def sent(self) -> None:
        """A motion command was published."""
        if self.last_input:
            lat = self.latencies
            lat[self.n_latencies % len(lat)] = self.clock() - self.last_input
            self.n_latencies += 1

    def status(self, target_rate: float) -> Status:
        """The window since the last call: the achieved rate, the share of due ticks missed."""
        now = self.clock()
        rate = share = 0.0
        missed_w = 0
        if self.window is not None and self.origin is not None:
            start, run0 = self.window
            ran = self.run_since - run0
            span = now - start
            if span > 0.0:
                rate = ran / span
                due = self.due(now) - (self.due(start) if start > self.origin else 0)
                missed_w = max(0, due - ran)
                share = missed_w / due if due > 0 else 0.0
            self.window = (now, self.run_since)
        level = OK
        if not self.lockstep:
            level = ERROR if share > self.ERROR_MISSED else WARN if share > self.WARN_MISSED else OK
        msg = f"{rate:.1f} Hz, {100 * share:.1f} % of ticks missed"
        p50, p99 = percentiles_ms(self.latencies[: self.n_latencies], (50, 99))
        if self.lockstep:
            msg = "lock-step: a tick per period of the sim"
        if self.clock_stopped:
            level, msg = WARN, "the sim clock (/clock) has stopped: robot stopped"
        return Status(
            "control loop",
            level,
            msg,
            {
                "target_rate": target_rate,
                "achieved_rate": f"{rate:.2f}",
                "ticks": self.ticks,
                "missed_ticks": self.missed(now),
                "missed_in_window": missed_w,
                "missed_share": f"{share:.4f}",
                "latency_p50_ms": p50,
                "latency_p99_ms": p99,
            },
        )


def checkpoint_status(saver: Any, log: Any) -> Status:
    if saver.last_error:
        level, msg = ERROR, f"not written: {saver.last_error}"
    elif log.last_error:
        level, msg = ERROR, f"trial log not written: {log.last_error}"
    else:
        level, msg = OK, f"trial {saver.saved_trial}"
    return Status(
        "checkpoint",
        level,
        msg,
        {
            "path": saver.path,
            "saved_trial": saver.saved_trial,
            "failures": saver.failures,
            "last_write_ms": f"{saver.last_write_s * 1e3:.2f}",
            "last_error": saver.last_error,
            "log_rows": log.rows,
            "log_failures": log.failures,
        },
    )


def learner_status(tr: Any) -> Status:
    """The trainer's trial, cells, epsilon, phase, budget and recent success; what it is doing
    in words (done: the robot stands, said at WARN so it is seen)."""
    a, recent = tr.agent, tr.results[-100:]
    succ = sum(r.success for r in recent) / len(recent) if recent else 0.0
    start = getattr(tr, "start_trial", 0)
    budget = "no limit" if tr.budget is None else f"{tr.budget - start} trials"
    done = tr.phase.value == "done"
    doing = "evaluating (nothing learnt)" if getattr(a, "frozen", False) else "learning"
    msg = (
        f"done at trial {a.trial}: the run's budget ({budget}) is spent, the robot stands"
        if done
        else f"{doing}: trial {a.trial}, {a.n_cells} cells, budget {budget}"
    )
    return Status("learner", WARN if done else OK, msg, {
        "trial": a.trial, "cells": a.n_cells, "epsilon": f"{a.epsilon:.3f}",
        "state": tr.phase.value, "success_last100": f"{succ:.3f}", "done": done,
        "run_started_at": start, "budget": "" if tr.budget is None else tr.budget,
        "frozen": bool(getattr(a, "frozen", False))})  # fmt: skip


class Faults:
    """Callbacks that failed: counted, the last one shown at ERROR for ``hold`` s after it."""

    def __init__(self, hold: float = 30.0) -> None:
        self.hold = hold
        self.count = 0
        self.last = ""
        self.when = -1e9

    def record(self, where: str, e: BaseException, now: float) -> str:
        self.count += 1
        self.last = f"{where}: {type(e).__name__}: {e}"
        self.when = now
        return self.last

    def status(self, now: float) -> Status:
        recent = now - self.when < self.hold
        return Status("faults", ERROR if recent else OK,
                      self.last if recent else "none recently",
                      {"callback_errors": self.count, "last_error": self.last})  # fmt: skip
