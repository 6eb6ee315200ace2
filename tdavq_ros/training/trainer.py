"""The trial state machine that every way of running TD-AVQ drives: headless and the ROS planner.

Plain Python, no ROS. The driver (the headless runner's loop, or the planner node's control tick)
hands the trainer one complete observation at a time and commands the action it returns::

    WAITING --observe--> RUNNING --observe ... goal or step limit--> RESETTING --world_reset-->
    WAITING ...  (or DONE after the trial budget)

- **WAITING**: the next observation starts a trial where the robot is (``task.reset``,
  ``agent.start_trial``), once the last trial's checkpoint is on disk (a background write is
  waited for: a kill at any moment then loses at most the running trial).
- **RUNNING**: each observation is one step of Fig. 3 (``task.step``, ``agent.step``); the trial
  ends on the task's terminal rule or at ``max_steps``, then: merge (every ``merge_every``
  trials, or when a merge was requested during the trial), log the result, autosave every
  ``save_every`` trials, and either DONE (the budget) or RESETTING.
- **RESETTING**: the driver resets the world however it can (the sim's service, a person, or not
  at all) and calls ``world_reset()``; the trainer returns -1 (stop) meanwhile.

``abort_trial()`` ends a running trial without learning from the cut (an input went silent, the
node was deactivated): it is logged with ``end = "aborted"`` and counts as a trial.
``relocate()`` carries a running trial on from a pose that jumped (a localiser's correction),
learning nothing from the jump.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum
from typing import Any

from .autosave import Autosaver
from .run_config import RunParams
from .settings import PlannerSettings
from .tasks import Obs, Task
from .trial_log import TrialLog, TrialResult


class Phase(str, Enum):
    WAITING = "waiting"
    RUNNING = "running"
    RESETTING = "resetting"
    DONE = "done"


class Trainer:
    def __init__(
        self,
        agent: Any,
        task: Task,
        max_steps: int,
        merge_every: int = RunParams.merge_every,
        budget: int | None = None,
        log: TrialLog | None = None,
        saver: Autosaver | None = None,
        save_every: int = PlannerSettings.save_every,
        extra_state: Callable[[], dict[str, Any]] | None = None,
        keep_results: int | None = None,
    ) -> None:
        """``budget``: stop (DONE) once the learner has finished this many trials in all
        (None: never). ``saver`` writes every ``save_every`` trials (0: only when asked) and
        at the budget's end; ``extra_state`` gives JSON saved beside the learner.
        ``keep_results``: ``results`` holds at least the last this many trials and at most
        twice as many (None: every trial, as a headless run returns them; an online run that
        goes on for days keeps its memory bounded, the trial log on disk has every row)."""
        self.agent, self.task = agent, task
        self.max_steps = max_steps
        self.merge_every = merge_every
        self.budget = budget
        self.log, self.saver, self.save_every = log, saver, save_every
        self.extra_state = extra_state
        if keep_results is not None and keep_results < 1:
            raise ValueError(f"keep_results must be >= 1 or None, got {keep_results}")
        self.keep_results = keep_results
        self.start_trial = 0  # the trial this run began at (a checkpoint's: ``start.py``)
        self.phase = Phase.DONE if self._over() else Phase.WAITING
        self.results: list[TrialResult] = []
        self.ret = 0.0  # return of the running trial
        self.on_trial_end: list[Callable[[TrialResult], None]] = []
        self._pending_merges: list[Callable[[int, int], None]] = []
        self._agent_step = agent.step
        self._task_step = task.step

    # -- the control tick ---------------------------------------------------------------------
    def observe(self, obs: Obs, blocked: bool | None = None) -> int:
        """One decision with a complete observation; the action to command (-1: stop).
        ``blocked``: whether the last action's move was blocked (None: the task judges it from
        the pose).

        Raises ValueError (the learner's, naming the value) for a state it refuses; nothing
        has changed in the learner then."""
        if self.phase is Phase.RUNNING:
            x, g, terminal, bumped = self._task_step(obs, blocked)
            u = self._agent_step(g, x, terminal, bumped)
            self.ret += g
            if terminal or self.agent.trial_steps >= self.max_steps:
                self._end_trial("goal" if terminal else "limit")
                return -1
            return u
        if self.phase is Phase.WAITING:
            if self.saver is not None and self.saver.busy:
                self.saver.flush()  # the last trial is on disk before the next one starts
            u = self.agent.start_trial(self.task.reset(obs))
            self.ret = 0.0
            self.phase = Phase.RUNNING
            return u
        return -1

    def finish_trial(self, end: str, ret: float) -> None:
        """End the running trial that someone else stepped (the compiled fast path,
        ``tdavq_ros.fast``): ``end`` is "goal" or "limit", ``ret`` its return. The learner
        must be where its own steps would have left it; the rest is ``observe``'s ending."""
        if self.phase is not Phase.RUNNING or end not in ("goal", "limit"):
            raise RuntimeError(
                f"finish_trial({end!r}) needs a running trial and an end of 'goal' or 'limit' "
                f"(phase: {self.phase.name})"
            )
        self.ret = ret
        self._end_trial(end)

    def world_reset(self) -> None:
        """The world is ready for the next trial: the next observation starts it."""
        if self.phase is Phase.RESETTING:
            self.phase = Phase.WAITING

    def relocate(self, obs: Obs, keep_traces: bool = False) -> int:
        """The robot's pose jumped without an action (a localiser relocalised it): the running
        trial goes on from ``obs``, nothing learnt from the jump (the traces cleared, or kept
        with ``keep_traces``); the action to command (-1: no trial is running)."""
        if self.phase is not Phase.RUNNING:
            return -1
        return self.agent.relocate(self.task.reset(obs), keep_traces)

    def abort_trial(self) -> bool:
        """End the running trial without learning from the cut; True if one was running."""
        if self.phase is not Phase.RUNNING:
            return False
        self._end_trial("aborted")
        return True

    # -- requests from outside ----------------------------------------------------------------
    def set_budget(self, budget: int | None) -> None:
        """A new trial budget (None: no limit), applied at once between trials: a run that was
        done goes on (it needs a reset first), one past the new budget is done."""
        self.budget = budget
        over = self._over()
        if self.phase is Phase.DONE and not over:
            self.phase = Phase.RESETTING
        elif self.phase in (Phase.WAITING, Phase.RESETTING) and over:
            self.phase = Phase.DONE

    def request_merge(self, done: Callable[[int, int], None]) -> bool:
        """Merge now between trials (True), or at the end of the running trial (False);
        ``done(before, after)`` is called with the cell counts either way."""
        if self.phase is Phase.RUNNING:
            self._pending_merges.append(done)
            return False
        done(*self._merge())
        return True

    def save_now(self) -> None:
        """Write a checkpoint now (between trials the learner holds no open trial)."""
        if self.saver is not None:
            self.saver.save(self.agent, self._extra())

    def close(self) -> None:
        if self.saver is not None:
            self.saver.close()
        if self.log is not None:
            self.log.close()

    # -- internals ------------------------------------------------------------------------------
    def _over(self) -> bool:
        return self.budget is not None and self.agent.trial >= self.budget

    def _merge(self) -> tuple[int, int]:
        a = self.agent
        if not hasattr(a, "merge"):
            return a.n_cells, a.n_cells
        return a.merge()

    def _extra(self) -> dict[str, Any]:
        extra = {"log_rows": self.log.rows if self.log is not None else None}
        if self.extra_state is not None:
            extra.update(self.extra_state())
        return extra

    def _end_trial(self, end: str) -> None:
        a = self.agent
        steps = a.trial_steps
        a.end_trial()
        merged = 0
        if (self.merge_every and a.trial % self.merge_every == 0) or self._pending_merges:
            before, after = self._merge()
            merged = before - after
            for done in self._pending_merges:
                done(before, after)
            self._pending_merges = []
        r = TrialResult(
            a.trial,
            steps,
            self.ret,
            end == "goal",
            a.n_cells,
            a.config.epsilon(a.trial - 1),
            merged,
            end,
        )
        self.results.append(r)
        keep = self.keep_results
        if keep is not None and len(self.results) > 2 * keep:
            del self.results[:-keep]  # amortised: one cut every `keep` trials
        if self.log is not None:
            self.log.append(r)
        done = self._over()
        self.phase = Phase.DONE if done else Phase.RESETTING
        if self.saver is not None and (
            done or (self.save_every and a.trial % self.save_every == 0)
        ):
            self.saver.save(a, self._extra())
        for cb in self.on_trial_end:
            cb(r)
