"""The planner's services: ``~/merge``, ``~/save`` (both wait for the running trial's end),
``~/continue`` (operator reset mode), and the set-parameters callback (a run-time change applies
at once or is refused with the reason). A mixin of the ``Planner`` node."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.task import Future
from std_srvs.srv import Trigger

from tdavq_ros.nodes.planner_params import DYNAMIC, check_change, trial_budget
from tdavq_ros.training.trainer import Phase


class PlannerServices:
    trainer: Any
    agent: Any
    resets: Any
    p: dict[str, Any]
    pending_saves: list[Future]
    lock: Any
    save_path: Any

    _publish_codebook: Any  # the node's

    async def _on_merge(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        if not hasattr(self.agent, "merge"):
            resp.success, resp.message = False, "the grid learner has no codebook to merge"
            return resp
        fut = Future()
        with self.lock:
            now = self.trainer.request_merge(lambda b, a: fut.set_result((b, a)))
        before, after = await fut
        if now:
            with self.lock:
                self._publish_codebook()
        resp.success = True
        when = "now" if now else "at the end of the trial"
        resp.message = f"merged {when}: cells before {before}, after {after}"
        return resp

    async def _on_save(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        fut = Future()
        with self.lock:
            self.pending_saves.append(fut)
            if self.trainer.phase is not Phase.RUNNING:
                self._save_and_answer()
        resp.success, resp.message = await fut
        return resp

    def _save_and_answer(self) -> None:
        """Write a checkpoint now (between trials) and answer the waiting ~/save calls."""
        saver = self.trainer.saver
        try:
            self.trainer.save_now()
            saver.flush(10.0)
            ok = not saver.last_error
            msg = (
                f"saved {self.save_path} at trial {self.agent.trial} ({self.agent.n_cells} cells)"
                if ok
                else f"save failed: {saver.last_error}"
            )
        except Exception as e:  # a save that cannot even be snapshotted
            ok, msg = False, f"save failed: {type(e).__name__}: {e}"
        for f in self.pending_saves:
            f.set_result((ok, msg))
        self.pending_saves = []

    def _on_continue(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self.lock:
            waiting = self.resets.operator_continue()
        if not waiting:
            resp.success = False
            resp.message = (
                f"not waiting for a person (phase {self.trainer.phase.value}, reset_mode "
                f"{self.p['reset_mode']})"
            )
            return resp
        resp.success = True
        resp.message = f"trial {self.agent.trial + 1} starts on the next observation"
        return resp

    # -- parameters at run time ------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Validate every change first (all or nothing), then apply each one at once. Read-only
        parameters never get here: ROS refuses them with "read-only" itself."""
        for prm in params:
            if prm.name == "use_sim_time" and self.trainer is not None:
                return SetParametersResult(
                    successful=False,
                    reason="use_sim_time is fixed while configured (the clock mode): cleanup, "
                    "set it, configure",
                )
            if prm.name in DYNAMIC:
                why = check_change(prm.name, prm.value, self.cfg)
                if why:
                    return SetParametersResult(successful=False, reason=f"{prm.name}: {why}")
        if self.trainer is not None:
            with self.lock:
                for prm in params:
                    if prm.name in DYNAMIC:
                        self._apply(prm.name, prm.value)
        return SetParametersResult(successful=True)

    def _apply(self, name: str, v: Any) -> None:
        self.p[name] = v
        tr, a = self.trainer, self.agent
        if name.startswith("learner."):
            key = name.split(".", 1)[1]
            a.config = a.config.replace(**{key: v})
            self.cfg = self.cfg.replace(learner=a.config)
            if not a.in_trial:
                a.epsilon = a.config.epsilon(a.trial)
        elif name == "run.merge_every":
            tr.merge_every = v
            self.cfg = self.cfg.replace(merge_every=v)
        elif name == "speed":
            self.speed = v or self.cfg.task.step * self.cfg.task.unit / self.period
        elif name == "max_trials":
            tr.set_budget(trial_budget(v, self.cfg))
            if tr.phase is Phase.RESETTING and self.active and not self.resets.active:
                self._begin_reset()
        elif name == "save_every":
            tr.save_every = v
        elif name == "reset_timeout":
            self.resets.timeout = v
        elif name in ("stale_after", "max_future"):
            setattr(self.gate, name, v)
        self.get_logger().info(f"parameter {name} = {v!r} applied")
