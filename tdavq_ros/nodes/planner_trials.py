"""The planner between trials: what it does when the trainer ends a trial, the reset loop's
wiring to a Trigger client, and what it shows (codebook, diagnostics). A mixin of the
``Planner`` node."""

from __future__ import annotations

from typing import Any

from rclpy.task import Future
from std_srvs.srv import Trigger

from tdavq_ros.nodes import ros_io
from tdavq_ros.nodes.planner_outputs import codebook_markers, diagnostics
from tdavq_ros.nodes.reset_loop import ResetLoop
from tdavq_ros.training.trainer import Phase
from tdavq_ros.training.trial_log import TrialResult


class PlannerTrials:
    trainer: Any
    agent: Any
    resets: ResetLoop
    p: dict[str, Any]
    active: bool
    closing: bool

    def _after_trial(self, r: TrialResult) -> None:
        """Called by the trainer when a trial has ended (logged, merged, autosaved)."""
        if self.closing:  # shutting down: the trainer has logged and saved it
            return
        a = self.agent
        self.trial_pub.publish(
            ros_io.trial_msg([r.trial, r.steps, r.ret, float(r.success), r.cells, r.epsilon])
        )
        if self.pending_saves:
            self._save_and_answer()
        if a.trial % self.p["snapshot_every"] == 0:
            self._publish_codebook()
        if a.trial % 100 == 0 or r.merged or r.end == "aborted":
            recent = self.trainer.results[-100:]
            ok = sum(x.success for x in recent) / len(recent)
            self.get_logger().info(
                f"trial {a.trial} ({r.end}): success over last {len(recent)} {ok:.0%}, "
                f"{a.n_cells} cells, eps {a.epsilon:.2f}"
                + (f", merged away {r.merged} cells" if r.merged else "")
            )
        if self.trainer.phase is Phase.DONE:
            self.trainer.saver.flush()
            self.get_logger().info(f"done after {a.trial} trials; checkpoint {self.save_path}")
            self._publish_codebook()
            if self.p["exit_when_done"]:
                raise SystemExit(0)
            return
        if self.active:
            self._begin_reset()  # else on activation

    def _make_reset_loop(self) -> ResetLoop:
        log = self.get_logger()
        client = self.reset_client

        def call() -> Future | None:
            if not client.service_is_ready():
                return None
            fut = client.call_async(Trigger.Request())
            fut.add_done_callback(self._guarded(self._on_reset_answer))
            return fut

        return ResetLoop(
            self.p["reset_mode"],
            self.p["reset_timeout"],
            call,
            client.remove_pending_request,
            self._world_reset,
            log_error=lambda m: log.error(m + " (robot stopped)", throttle_duration_sec=5.0),
            log_info=log.info,
            name=f"reset service {self.p['reset_service']}",
        )

    def _on_reset_answer(self, fut: Future) -> None:
        self.resets.answered(fut)

    def _begin_reset(self) -> None:
        self.resets.begin()
        if self.resets.waiting_operator:
            self.get_logger().info(
                f"trial {self.agent.trial} ended: waiting for a person to put the robot back and "
                f"call {self.get_fully_qualified_name()}/continue"
            )

    def _world_reset(self) -> None:
        self.need_seq = self.seq  # start on an observation newer than this moment
        self.trainer.world_reset()

    # -- outputs for people and bags -------------------------------------------------------------
    def _publish_codebook(self) -> None:
        a = self.agent
        cw, q = a.codewords, a.q
        self.snapshot_pub.publish(ros_io.snapshot_msg(cw, q, a.config.scale))
        size = 0.3 * self.cfg.task.step * self.cfg.task.unit
        self.codebook_pub.publish(
            codebook_markers(
                cw,
                q,
                self.task.directions,
                self.p["frame_id"],
                self.get_clock().now().to_msg(),
                size,
            )
        )

    def _diagnostics(self) -> None:
        arr = diagnostics(self)
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)
