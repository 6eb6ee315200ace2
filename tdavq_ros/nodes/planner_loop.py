"""The planner's control loop, two ways (``control_loop``), its tick statistics, and the
silence watchdog (a silent input stops the robot and aborts the running trial).

- ``timer`` (default): an executor timer at ``control_rate``.
- ``thread``: a thread of its own ticks at absolute deadlines, reading the latest inputs under
  the node's lock and publishing from that thread, while the executor only receives.

Measured side by side (``bench/bench_ros.py``, README: Speed), ``timer`` won here: the thread
pays for the GIL it shares with the executor. A third way, the timer in its own callback group
on rclpy's MultiThreadedExecutor, was measured too and removed: 230 Hz of 1000, and at 50 Hz its
inputs starved for longer than ``input_timeout``. A mixin of the ``Planner`` node.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from tdavq_ros.training.trainer import Phase


class PlannerLoop:
    control_loop: str
    period: float
    lockstep: bool
    tick_times: Any
    missed: int
    ticks: int
    _loop: threading.Thread | None
    _loop_stop: threading.Event
    active: bool
    silent: list[str]
    heard: dict[str, float]
    task: Any
    trainer: Any
    gate: Any
    resets: Any
    p: dict[str, Any]

    def _count_tick(self) -> None:
        w = time.perf_counter()
        if self.tick_times and not self.lockstep and w - self.tick_times[-1] > 1.5 * self.period:
            self.missed += int((w - self.tick_times[-1]) / self.period - 0.5)
        self.tick_times.append(w)
        self.ticks += 1

    def _control_timer(self) -> Any:
        """The real-time tick for control_loop timer (thread: started on activate)."""
        if self.control_loop == "thread":
            return None
        return self.create_timer(self.period, self._guarded(self._tick))

    def _stop_loop(self) -> None:
        if self._loop is not None:
            self._loop_stop.set()
            self._loop.join(5.0)
            self._loop = None

    def _run_loop(self) -> None:
        """control_loop thread: ticks at absolute deadlines (no drift); a late tick is counted
        as missed by _count_tick and the schedule restarts from now."""
        period, clock, tick = self.period, time.perf_counter, self._guarded(self._tick)
        nxt = clock() + period
        while not self._loop_stop.is_set():
            delay = nxt - clock()
            if delay > 0:
                time.sleep(delay)
            tick()
            nxt += period
            if clock() > nxt:  # overran a whole period: skip, do not burst
                nxt = clock() + period

    def _tick(self) -> None:
        """Real-time control tick (a timer at control_rate on the node's clock)."""
        if not self.active:
            return
        self._count_tick()
        if self._check_silence():
            return
        self._step(self._now())

    def _watchdog(self) -> None:
        """Lock-step: ticks come with the observations; stop if they stop coming."""
        if self.active:
            self._check_silence()

    def _poll_reset(self) -> None:
        if self.active:  # a reset (homing) moves the robot: only while active
            self.resets.poll()

    def _check_silence(self) -> bool:
        """True (and the robot stopped, the running trial aborted) while an input is silent."""
        wall = time.monotonic()
        self.silent = [
            k for k in self.task.needs if wall - self.heard.get(k, -1e9) > self.p["input_timeout"]
        ]
        if not self.silent:
            return False
        for k in self.silent:  # a new driver may start its clock anywhere
            self.gate.forget(k)
        if self.trainer.phase is Phase.RUNNING:
            self.get_logger().warn(
                f"input silent for {self.p['input_timeout']} s ({', '.join(self.silent)}): "
                f"robot stopped, trial {self.agent.trial + 1} aborted"
            )
            self.trainer.abort_trial()
        self._publish(-1, self._now())
        return True
