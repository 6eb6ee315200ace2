"""Between trials in an online run: what happens when a trial ends, the reset loop, and the
requests that wait for a trial boundary (merge, save), ROS-free.

The online session holds one ``TrialCycle``. When the trainer ends a trial, the cycle tells the
node's outputs (``on_trial``, ``on_codebook`` every ``snapshot_every`` trials, ``on_done`` at the
budget), answers the saves that waited for it, logs progress, and starts the reset (only while
active: a reset may move the robot). ``merge`` and ``save`` answer at once between trials, or at
the end of the running trial.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .online_status import Hooks
from .reset_loop import ResetLoop
from .settings import PlannerSettings
from .trainer import Phase, Trainer
from .trial_log import TrialResult

#: s a ``~/save`` waits for its write before it answers that the save failed
SAVE_WAIT = 10.0


class TrialCycle:
    def __init__(
        self,
        trainer: Trainer,
        settings: PlannerSettings,
        call_reset: Callable[[], Any | None],
        cancel_reset: Callable[[Any], None],
        on_world_reset: Callable[[], None],
        hooks: Hooks,
        wall: Callable[[], float],
    ) -> None:
        self.trainer, self.s, self.hooks = trainer, settings, hooks
        self.on_world_reset = on_world_reset
        self.resets = ResetLoop(
            settings.reset_mode,
            settings.reset_timeout,
            call_reset,
            cancel_reset,
            self._world_reset,
            log_error=lambda m: hooks.error(m + " (robot stopped)"),
            log_info=hooks.info,
            name=f"reset service {settings.reset_service}",
            clock=wall,
        )
        self.active = False
        self.closing = False
        self.pending_saves: list[Callable[[bool, str], None]] = []
        trainer.on_trial_end.append(self._after_trial)

    def activate(self) -> None:
        self.active = True
        tr = self.trainer
        if tr.phase is Phase.RESETTING and not self.resets.active:
            self.begin_reset()  # a trial aborted while inactive: reset now that we may move
        elif tr.phase is Phase.DONE:  # never silent: a finished budget says so
            self.hooks.warn(
                f"nothing to do: this run's budget of {tr.budget - tr.start_trial} trials is "
                f"done (trial {tr.agent.trial}); the robot stands. Set max_trials (trials of "
                "this run; -1: no limit) to go on"
            )

    def begin_reset(self) -> None:
        self.resets.begin()
        if self.resets.waiting_operator:
            self.hooks.info(
                f"trial {self.trainer.agent.trial} ended: waiting for a person to put the robot "
                "back and call ~/continue"
            )

    def _world_reset(self) -> None:
        self.on_world_reset()
        self.trainer.world_reset()

    def _after_trial(self, r: TrialResult) -> None:
        """The trainer ended a trial (logged, merged, autosaved)."""
        if self.closing:  # shutting down: the trainer has logged and saved it
            return
        a, tr = self.trainer.agent, self.trainer
        self.hooks.trial(r)
        if self.pending_saves:
            self._save_and_answer()
        if a.trial % self.s.snapshot_every == 0:
            self.hooks.codebook()
        if a.trial % 100 == 0 or r.merged or r.end == "aborted":
            recent = tr.results[-100:]
            ok = sum(x.success for x in recent) / len(recent)
            merged = f", merged away {r.merged} cells" if r.merged else ""
            self.hooks.info(
                f"trial {a.trial} ({r.end}): success over last {len(recent)} {ok:.0%}, "
                f"{a.n_cells} cells, eps {a.epsilon:.2f}{merged}"
            )
        if tr.phase is Phase.DONE:
            tr.saver.flush()
            self.hooks.info(f"done after {a.trial} trials; checkpoint {tr.saver.path}")
            self.hooks.codebook()
            self.hooks.done()
        elif self.active:
            self.begin_reset()  # else on activation

    # -- requests ------------------------------------------------------------------------------
    def poll_reset(self) -> None:
        if self.active:  # a reset (homing) moves the robot: only while active
            self.resets.poll()

    def reset_answered(self, fut: Any) -> None:
        self.resets.answered(fut)

    def operator_continue(self) -> tuple[bool, str]:
        """``~/continue``: (success, message)."""
        if not self.resets.operator_continue():
            phase = self.trainer.phase.value
            return (
                False,
                f"not waiting for a person (phase {phase}, reset_mode {self.s.reset_mode})",
            )
        return True, f"trial {self.trainer.agent.trial + 1} starts on the next observation"

    def merge(self, done: Callable[[int, int], None]) -> bool:
        """Merge now between trials (True) or at the end of the running trial (False);
        ``done(before, after)`` gets the cell counts. ValueError for the grid learner."""
        if not hasattr(self.trainer.agent, "merge"):
            raise ValueError("the grid learner has no codebook to merge")
        return self.trainer.request_merge(done)

    def save(self, done: Callable[[bool, str], None]) -> None:
        """Write a checkpoint now between trials, or at the end of the running one;
        ``done(ok, message)``."""
        self.pending_saves.append(done)
        if self.trainer.phase is not Phase.RUNNING:
            self._save_and_answer()

    def merge_request(self) -> tuple[bool, str]:
        """``~/merge``, answered at once: (success, message); the counts are logged when it
        happens (at once between trials, else at the end of the running trial)."""
        got: list[tuple[int, int]] = []

        def merged(before: int, after: int) -> None:
            got.append((before, after))
            self.hooks.info(f"~/merge: cells before {before}, after {after}")

        try:
            now = self.merge(merged)
        except ValueError as e:
            return False, str(e)
        if now:
            self.hooks.codebook()
            return True, f"merged now: cells before {got[0][0]}, after {got[0][1]}"
        a = self.trainer.agent
        return True, (f"merge at the end of trial {a.trial + 1} ({a.n_cells} cells now; the "
                      "result is logged)")  # fmt: skip

    def save_request(self) -> tuple[bool, str]:
        """``~/save``, answered at once: the result now between trials, else at the end of the
        running trial (logged)."""
        got: list[tuple[bool, str]] = []

        def saved(ok: bool, msg: str) -> None:
            got.append((ok, msg))
            (self.hooks.info if ok else self.hooks.error)(f"~/save: {msg}")

        self.save(saved)
        if got:
            return got[0]
        return (
            True,
            f"save at the end of trial {self.trainer.agent.trial + 1} (the result is logged)",
        )

    def _save_and_answer(self) -> None:
        tr, saver = self.trainer, self.trainer.saver
        try:
            tr.save_now()
            a = tr.agent
            if not saver.flush(SAVE_WAIT):  # a hung disk: say so rather than "saved"
                ok, msg = False, f"save failed: the write did not end within {SAVE_WAIT:g} s"
            elif saver.last_error:
                ok, msg = False, f"save failed: {saver.last_error}"
            else:
                ok, msg = True, f"saved {saver.path} at trial {a.trial} ({a.n_cells} cells)"
        except Exception as e:  # a save that cannot even be snapshotted
            ok, msg = False, f"save failed: {type(e).__name__}: {e}"
        for done in self.pending_saves:
            done(ok, msg)
        self.pending_saves = []

    def finish(self) -> None:
        """At the end: every finished trial on disk, the log closed (the open trial is lost)."""
        if self.closing:
            return
        self.closing = True
        tr = self.trainer
        tr.saver.flush()
        if tr.saver.saved_trial < tr.agent.trial or self.pending_saves:
            tr.abort_trial()  # the open trial cannot be saved half-way; finished ones can
            tr.save_now()
        tr.close()
