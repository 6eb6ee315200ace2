"""An online run, ROS-free: what the planner node holds and drives.

The node converts messages to numpy and calls in; the session answers with the velocity to
command. ``on_input`` passes a message through the input gate (in lock-step a new period's
complete observation is the control tick); ``tick`` is a real-time control tick: a silent
input stops the robot and aborts the trial, else the running move goes on or ends, and an ended
move is one learner decision (``motion/``). ``trials`` (a ``TrialCycle``) is what happens
between trials; ``check`` / ``apply`` change a setting at run time; ``statuses`` is what
``/diagnostics`` shows. Time comes from the caller (``now``: the node's clock, sim time in
lock-step) and from the ``wall`` clock given at construction, so it is tested with a fake.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from . import online_settings
from .input_gate import InputGate
from .localization import Localization, localized
from .motion import (
    DIFFERENTIAL,
    OBSTACLE,
    REACHED,
    STOP,
    Cmd,
    Lattice,
    Motion,
    MoveLimits,
    PoseHistory,
    on_lattice,
    snap,
)
from .online_status import (
    Faults,
    Hooks,
    LoopStats,
    Status,
    checkpoint_status,
    learner_status,
)
from .run_config import RunConfig
from .settings import PlannerSettings
from .start import open_trainer
from .trainer import Phase
from .trial_cycle import TrialCycle
from .trial_log import TrialResult


class OnlineSession:
    def __init__(
        self,
        cfg: RunConfig,
        settings: PlannerSettings,
        *,
        lockstep: bool,
        sim_time: bool = False,
        call_reset: Callable[[], Any | None],
        cancel_reset: Callable[[Any], None],
        hooks: Hooks | None = None,
        wall: Callable[[], float] = time.monotonic,
        background: bool = True,
    ) -> None:
        """``call_reset()`` starts a reset request (a future, or None: no service);
        ``hooks``: the node's outputs and log. ``wall`` times silence, resets and the loop:
        the wall clock, or the ROS clock in free-running sim time (``sim_time``). ValueError
        for a drive the task cannot have."""
        self.cfg, self.s, self.lockstep, self.wall = cfg, settings, lockstep, wall
        self.hooks = h = hooks or Hooks()
        self.task = cfg.make_task()
        if settings.drive == DIFFERENTIAL and cfg.task.kind != "maze":
            raise ValueError(
                f"drive: differential cannot drive task kind {cfg.task.kind!r}: its actions "
                "move in any planar direction at once (use drive: holonomic)"
            )
        self.period = 1.0 / settings.control_rate
        self.loc: Localization | None = None  # map_pose: the pose composed from a localiser's
        if settings.map_pose:
            if lockstep or cfg.task.kind != "maze":
                raise ValueError(
                    "map_pose: true composes a localiser's pose with odometry on a mobile base "
                    "(a maze task, real or sim time), not in lock-step or on a peg"
                )
            self.loc = Localization(settings.relocalization_jump, settings.map_pose_travel)
        composed = {"pose": settings.odom_frame} if self.loc else {}
        self.gate = InputGate(
            settings.frame_id, self.task.reject, settings.stale_after, settings.max_future,
            settings.max_pose_std, composed, tuple(composed),
        )  # fmt: skip
        # where the robot was at a stamp (a scan's): the pose input's own poses
        self.history = self.loc.history if self.loc else PoseHistory()
        self.trainer = open_trainer(
            cfg, self.task, settings, background=background, on_error=h.error, info=h.info
        )
        self.trainer.on_trial_end.append(self._trial_ended)  # before the cycle's own hook
        self.trials = TrialCycle(self.trainer, settings, self._calling(call_reset), cancel_reset,
                                 self._world_reset, h, wall)  # fmt: skip
        self.stats = LoopStats(lockstep, clock=wall) if sim_time else LoopStats(lockstep)
        self.step_m = self.task.params.step * self.task.params.unit  # one move, in metres
        # a scanner on `range` (subscribed by the node): mobile tasks with a stop_distance
        self.scanning = settings.stop_distance > 0.0 and cfg.task.kind == "maze"
        if settings.move_target == "lattice" and cfg.task.kind != "maze":
            raise ValueError(
                f"move_target: lattice needs the compass actions of a maze task, not task kind "
                f"{cfg.task.kind!r} (use step or auto)"
            )
        # the lattice the trial's moves end on (``motion/lattice.py``), and the task's own: its
        # workspace's (a map's) corner, where the worlds put their lattice
        self.lattice: Lattice | None = None
        ws = self.task.workspace
        self.home = (Lattice(ws[0] * self.task.params.unit, ws[1] * self.task.params.unit,
                             self.step_m) if ws else None)  # fmt: skip
        lim = MoveLimits.of(settings, self.step_m, self.period, self._lattice())
        self.motion = Motion(lim, self.task.directions, h.decision)
        self.active = False
        self.latest: dict[str, Any] = {}  # the last accepted value of each input
        self.heard: dict[str, float] = {}  # wall time of the last accepted message per input
        self.silent: list[str] = []
        self.seq = 0  # complete observations seen
        self.need_seq = 0  # a trial starts on an observation newer than this one
        # real time: and on a pose stamped after the reset ended, as far as can be told: at
        # least as long after the last pose before the call as the reset took (a pose in
        # flight when the reset answered is the last trial's, not the new start)
        self.called: tuple[float, float] | None = None  # (the pose's stamp, wall) at the call
        self.start_after = -math.inf
        self.stepped_seq = -1  # the observation the last learner step used
        self.last_tick = -1.0  # lock-step: the clock period of the last tick
        self.reset_mark = -1.0  # lock-step: the period that ended the last trial
        self.pending: float | None = None  # lock-step: a period answered after the reset
        # lock-step: wall time the last period was answered. The sim speaks only after the
        # answer, so its silence counts from then: the planner's own waits (a checkpoint
        # write, a reset) are not the sim's silence, and must not abort a trial on a busy
        # machine (that made a lock-step run depend on load)
        self.answered = -1e9
        self.obs_t = 0.0  # when the latest complete observation was seen (move time base)
        self.faults = Faults()

    @property
    def agent(self) -> Any:
        return self.trainer.agent

    # -- inputs and ticks -----------------------------------------------------------------------
    def on_input(self, name: str, frame: str, value: Any, stamp: float, now: float) -> Cmd | None:
        """One message. Returns the velocity to command now when it is a lock-step tick."""
        if not self.gate.check(name, frame, value, stamp, now):
            return None
        if self.loc is not None and name != "range":
            value = localized(self, name, value, stamp, now)
            if value is None:
                return None
        elif name == "pose":
            self.history.add(stamp, (float(value[0]), float(value[1]), _yaw(value)))
        self.latest[name] = value
        self.heard[name] = self.wall()
        needs, stamps = self.task.needs, self.gate.stamp
        if name not in needs:  # the scan: read by the running move, never a tick
            return None
        self.stats.heard()
        if not all(k in self.latest and stamps.get(k) == stamp for k in needs):
            return None
        self.seq += 1
        self.obs_t = stamp if self.lockstep else now  # when this pose was seen, for the move
        if not (self.lockstep and self.active and stamp > self.last_tick):
            return None
        # lock-step: the sim advanced the clock by one period; this is that period's
        # complete observation, so this is the control tick
        self.last_tick = stamp
        self.stats.tick(self.period)
        self.silent = []
        v = self._step(stamp)
        self.answered = self.wall()
        if self.trials.resets.calling:
            # a trial ended and the world is being reset: the sim holds its clock until this
            # period is answered, so answer it once the reset is done (reset_answered); every
            # observation after it is then the new trial's
            self.pending = stamp
            return None
        return v

    def reset_answered(self, fut: Any) -> tuple[Cmd, float] | None:
        """The reset service answered; in lock-step, the (velocity, stamp) answering the
        period that waited for it (None: nothing to publish)."""
        self.trials.reset_answered(fut)
        if self.pending is None or self.trials.resets.calling or not self.active:
            return None
        stamp, self.pending = self.pending, None
        v = self._step(stamp)
        self.answered = self.wall()
        return v, stamp

    def tick(self, now: float) -> Cmd | None:
        """A real-time control tick (None while inactive: nothing is published)."""
        if not self.active:
            return None
        self.stats.tick(self.period)
        if self.check_silence():
            return STOP
        return self._step(now)

    def check_silence(self) -> bool:
        """True (the robot to be stopped, the running trial aborted) while an input is
        silent; lock-step calls it from a wall-clock watchdog. Lock-step counts silence from
        the latest of the input's last message, the planner's last answer and its activation,
        and never while a period waits for the reset (the sim waits for the planner then, not
        the reverse)."""
        wall = self.wall()
        if self.lockstep and self.pending is not None:
            return False
        since = self.answered if self.lockstep else -1e9
        self.silent = [
            k
            for k in self.task.needs
            if wall - max(self.heard.get(k, -1e9), since) > self.s.input_timeout
        ]
        if self.loc is not None and (self.loc.loc.map_odom is None or self.loc.lost()):
            self.silent.append("map_pose")  # no fix yet, or none over map_pose_travel
        if not self.silent:
            return False
        for k in self.silent:  # a new driver may start its clock anywhere
            self.gate.forget(k)
        if "pose" in self.silent:
            self.start_after = -math.inf
        if self.trainer.phase is Phase.RUNNING:
            self.hooks.warn(
                f"input silent for {self.s.input_timeout} s ({', '.join(self.silent)}): "
                f"robot stopped, trial {self.agent.trial + 1} aborted"
            )
            self.trainer.abort_trial()
        self.motion.stop()
        return True

    def _lattice_for(self, start: Any) -> Lattice:
        """The lattice a trial's moves end on (``motion/lattice.py``): the task's while the
        trial starts near one of its points, else the last one's, else one through the
        start."""
        for lat in (self.home, self.lattice):
            if on_lattice(start, lat):
                return lat
        return Lattice.through(start, self.step_m)

    def _observed(self) -> dict[str, Any]:
        """What the learner observes: the latest inputs; with lattice moves and
        ``lattice_state``, the pose at the lattice point nearest it (``snap``)."""
        obs = {k: self.latest[k] for k in self.task.needs}
        lattice = self.move_lattice()
        if self.s.lattice_state and lattice is not None:
            obs["pose"] = snap(obs["pose"], lattice)
        return obs

    def move_lattice(self) -> Lattice | None:
        """The lattice the running trial's moves end on (None: moves of one step)."""
        return self.lattice if self._lattice() else None

    def _lattice(self) -> bool:
        mt = self.s.move_target
        return mt == "lattice" or (mt == "auto" and self.cfg.task.kind == "maze")

    def scan(self) -> Any:
        """The scan a move may read now, or None: lock-step, that of this period's
        observation; else one heard within ``input_timeout``, moved to where the robot is
        now by the poses' motion since its stamp (``Scan.moved``)."""
        sc = self.latest.get("range")
        if sc is None or self.s.stop_distance <= 0.0:
            return None
        if self.lockstep:
            return sc if self.gate.stamp.get("range") == self.gate.stamp.get("pose") else None
        if self.wall() - self.heard["range"] > self.s.input_timeout:
            return None
        d = self.history.since(self.gate.stamp["range"])
        return sc if d is None or d == (0.0, 0.0, 0.0) else sc.moved(*d)

    def _step(self, now: float) -> Cmd:
        """A control tick: the running move goes on, or ends and the learner decides (one Fig. 3
        step on the latest observation), or a trial starts; the velocity to command."""
        tr, mo = self.trainer, self.motion
        fresh = self.seq != self.stepped_seq
        if tr.phase is Phase.RUNNING:
            out = mo.held
            if out is None:
                if mo.move is None:  # no move while running: never expected; stand still
                    return mo.stop()
                pose, wrench = self.latest["pose"], self.latest.get("wrench")
                out = mo.move.observe(pose, self.obs_t, wrench, self.scan()) if fresh else None
                out = out or mo.move.timed_out(now)
                self.stepped_seq = self.seq
                if out is None:
                    return mo.command(now)
            elif not fresh:
                return STOP  # a decision that failed waits for the next observation
            return self._decide(out, now)
        if tr.phase is Phase.WAITING and self._ready():
            return self._decide(None, now)
        return mo.stop()

    def _ready(self) -> bool:
        """A trial may start: a complete observation newer than the reset, the last trial on
        disk (so a kill loses at most the running trial).

        Real time: the write is off the control path; while it lasts the robot stands between
        trials and the next tick looks again. Lock-step: the trial starts on this period and
        the trainer waits for the write (the sim's clock waits for the answer). Standing a
        period instead made the run depend on how long the disk took: in a realistic sim
        each period draws odometry noise, so one more period shifted the noise stream."""
        # every needed input is there: real time ticks only while none is silent, lock-step
        # only on a period's complete observation
        if self.lockstep:
            # the first observation of a period after the one that ended the last trial (the
            # sim's reset opens a new period), whichever of the reset's answer and it came first
            return self.last_tick > self.reset_mark
        return (self.seq > self.need_seq and self.gate.stamp.get("pose", 0.0) > self.start_after
                and not self.trainer.saver.busy)  # fmt: skip

    def _decide(self, outcome: str | None, now: float) -> Cmd:
        """The learner takes the ended move's outcome (None: a trial starts) with the latest
        observation and gives the next action, whose move starts here. A move whose path a
        scan shows blocked ends at once (an obstacle) and the learner decides again on the same
        observation (within the trial's step limit)."""
        if outcome is None and self._lattice():  # a trial starts: the lattice of its moves
            self.lattice = self._lattice_for(self.latest["pose"])
        while True:
            trial = self.agent.trial + 1
            try:
                blocked = None if outcome is None else outcome != REACHED
                u = self.trainer.observe(self._observed(), blocked)
            except ValueError as e:  # the learner refused the state: a rejection, not a fault
                self.gate.rejected["learner"] += 1
                self.hooks.warn(f"state refused: {e}")
                return self.motion.hold(outcome)
            except Exception:  # a fault (the node counts it): stand still, retry on the next pose
                self.motion.hold(outcome)
                raise
            self.stepped_seq = self.seq
            pose = self.latest["pose"]
            if outcome is not None:
                self.motion.ended(outcome, now, trial)
            if u < 0:
                return self.motion.stop()
            v = self.motion.start(u, pose, self.obs_t, self.scan(), self.move_lattice())
            if v != OBSTACLE:
                return v
            outcome = OBSTACLE

    # -- lifecycle ------------------------------------------------------------------------------
    def activate(self) -> None:
        self.active = True
        self.stats.restart()  # no tick falls due while inactive
        self.heard.clear()  # inputs must be heard anew before anything moves
        # lock-step counts silence from activation too: the sim holds its clock and publishes
        # the held period again within idle_republish, so a silence found at once was none,
        # and the watchdog's stop, stamped with the held period, would answer it: one period
        # would pass with the robot standing, drawing odometry noise the run then depends on
        self.answered = self.wall() if self.lockstep else -1e9
        self.trials.activate()

    def deactivate(self) -> bool:
        """Stop: the running trial is aborted (no learning from the pause); True if one was."""
        self.active = self.trials.active = False
        self.stats.pause()  # the ticks missed so far stay in the total
        self.motion.stop()
        return self.trainer.abort_trial()

    def finish(self) -> None:
        self.trials.finish()

    def _trial_ended(self, r: TrialResult) -> None:
        self.reset_mark = self.last_tick  # lock-step: the next trial starts after this period

    def _calling(self, call: Callable[[], Any | None]) -> Callable[[], Any | None]:
        def start() -> Any | None:
            fut = call()
            if fut is not None:
                self.called = (self.gate.stamp.get("pose", -math.inf), self.wall())
            return fut

        return start

    def _world_reset(self) -> None:
        self.need_seq = self.seq  # real time: a trial starts on an observation newer than this
        if self.called is not None and not self.lockstep:
            stamp, wall = self.called
            self.start_after = stamp + (self.wall() - wall)
            self.called = None

    def fault(self, where: str, e: BaseException) -> None:
        """A callback failed: counted, logged; the caller commands zero (a move goes on at
        the next tick; a decision that failed is tried again on the next observation)."""
        what = self.faults.record(where, e, self.wall())
        self.hooks.error(f"callback failed ({self.faults.count} so far), robot stopped: {what}")

    # -- settings at run time (``online_settings.py``) -------------------------------------
    def check(self, name: str, value: Any) -> str | None:
        """Why a run-time change is refused, or None."""
        return online_settings.check(self, name, value)

    def apply(self, name: str, value: Any) -> None:
        """Apply a change ``check`` accepted, at once."""
        online_settings.apply(self, name, value)

    # -- what /diagnostics shows ----------------------------------------------------------------
    def statuses(self) -> list[Status]:
        """control loop, motion, learner, inputs, reset, checkpoint, faults."""
        tr = self.trainer
        return [
            self.stats.status(self.s.control_rate),
            self.motion.status(),
            learner_status(tr),
            self.gate.status(self.silent),
            self.trials.resets.status(tr.phase.value),
            checkpoint_status(tr.saver, tr.log),
            self.faults.status(self.wall()),
            *((self.loc.status(),) if self.loc is not None else ()),
        ]


def _yaw(pose: Any) -> float:
    """A pose's heading (rad): a bare position (headless) has none."""
    return float(pose[2]) if len(pose) > 2 else 0.0
