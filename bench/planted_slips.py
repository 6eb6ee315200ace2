"""Planted slips: behaviour changes a robot user would meet, each with the tests that must fail.

    python bench/planted_slips.py [NAME ...] [--list] [--clean]

mutmut's operators change one token; these are the slips a person makes (a guard dropped, the
wrong outcome compared, a default left in), found by planting them one at a time and running
the whole suite. Each is kept here with the tests that catch it, so a later change can be
checked against the set: every slip is planted in a copy of the working tree of its own
(``.mutation/slips/``, git-ignored; the checkout is never touched), the named tests run there
(real processes too: ``PYTHONPATH`` points them at the copy), and a slip that no test catches is
printed as SURVIVED; tests that did not run (a node id renamed away, a collection error) are
printed as ERROR, never as caught. ``--clean`` runs the same tests without the slips (each must
pass, or its ``caught`` means nothing). Exit code 1 if any slip is not caught.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / ".mutation" / "slips"


@dataclass(frozen=True)
class Slip:
    name: str
    what: str  # the behaviour it breaks, in a user's words
    path: str
    old: str  # the text replaced (must occur exactly once)
    new: str
    tests: tuple[str, ...]


SLIPS = [
    Slip(
        "timeout-not-a-bump",
        "a timed-out move is told to the learner as a move that reached",
        "tdavq_ros/training/online.py",
        "blocked = None if outcome is None else outcome != REACHED",
        'blocked = None if outcome is None else outcome == "blocked"',
        ("test/test_online.py::test_a_move_that_times_out_is_told_to_the_learner_as_a_bump",),
    ),
    Slip(
        "new-run-claims-old-checkpoint",
        "a new run reports the old checkpoint's trial as saved and leaves it beside its own log",
        "tdavq_ros/training/start.py",
        "saved_trial=agent.trial if keep else -1,",
        "saved_trial=agent.trial,",
        (
            "test/test_online.py::"
            "test_a_new_run_over_an_old_checkpoint_leaves_a_consistent_pair_when_stopped_early",
        ),
    ),
    Slip(
        "stale-command-kept",
        "the realistic base in real time keeps its last velocity after cmd_timeout",
        "sim_bridge/sim_node.py",
        """            self.cmd = STOP  # stale: stop, as real drivers do
            if self.real is not None:
                self.real.command(self.cmd, now)""",
        """            self.cmd = STOP  # stale: stop, as real drivers do""",
        (
            "test/test_robot_motion.py::"
            "test_a_realistic_base_stops_within_cmd_timeout_of_a_silent_planner[realtime-1.0]",
        ),
    ),
    Slip(
        "snapshot-every-zero",
        "snapshot_every: 0 is accepted (the first trial's end divides by it)",
        "tdavq_ros/training/settings.py",
        '"publish ~/snapshot and ~/codebook every N trials", ge=1,',
        '"publish ~/snapshot and ~/codebook every N trials", ge=0,',
        (
            "test/test_settings.py::"
            "test_a_setting_that_would_divide_or_spin_at_zero_is_refused_at_its_edge",
        ),
    ),
    Slip(
        "reset-begun-while-inactive",
        "a trial aborted by deactivation starts its reset (homing moves the robot) at once",
        "tdavq_ros/training/trial_cycle.py",
        """        elif self.active:
            self.begin_reset()  # else on activation""",
        """        else:
            self.begin_reset()""",
        (
            "test/test_lifecycle.py::"
            "test_nothing_moves_and_no_reset_is_called_while_inactive_in_any_phase",
        ),
    ),
    Slip(
        "reset-polled-while-inactive",
        "a reset that timed out is retried while the planner is inactive",
        "tdavq_ros/training/trial_cycle.py",
        """        if self.active:  # a reset (homing) moves the robot: only while active
            self.resets.poll()""",
        """        self.resets.poll()""",
        (
            "test/test_lifecycle.py::"
            "test_nothing_moves_and_no_reset_is_called_while_inactive_in_any_phase",
        ),
    ),
    Slip(
        "turn-bumps-from-turns",
        "a differential move's stall window starts at the move, not the drive: a slow turn "
        "fills it and the drive is read as a bump",
        "tdavq_ros/training/motion/move.py",
        "if t - self.t_win >= lim.stall_time * (1.0 - _EPS):",
        "if t - self.t0 >= lim.stall_time * (1.0 - _EPS):",
        (
            "test/test_drive.py::"
            "test_a_slow_turn_is_not_blocked_and_a_drive_into_a_wall_is_blocked_from_its_own_start",
        ),
    ),
    Slip(
        "no-back-up",
        "a lattice move blocked part way leaves the robot at the wall, off the lattice",
        "tdavq_ros/training/motion/move.py",
        "if out is None or out == REACHED or not self.lim.back_up or self.home():",
        "if True:",
        (
            "test/test_drive.py::"
            "test_a_lattice_move_ends_at_its_target_and_a_blocked_one_backs_up_to_its_start",
        ),
    ),
    Slip(
        "scan-not-turned",
        "under way, the scan's beams are read in the world's frame, not turned by the base's yaw",
        "tdavq_ros/training/motion/move.py",
        "return scan.ahead(heading - self.yaw, lim.radius) <= min(reach, end)",
        "return scan.ahead(heading, lim.radius) <= min(reach, end)",
        (
            "test/test_drive.py::"
            "test_a_differential_move_reads_its_scan_at_the_drive_start_and_while_it_drives",
        ),
    ),
    Slip(
        "sideways-for-differential",
        "a differential base is sent the holonomic velocity (linear.y)",
        "tdavq_ros/training/motion/running.py",
        "        if lim.drive == DIFFERENTIAL:\n            self.move = DiffMove(",
        "        if False:\n            self.move = DiffMove(",
        (
            "test/test_drive.py::"
            "test_a_move_turns_in_place_towards_the_heading_then_drives_along_it",
        ),
    ),
    Slip(
        "sim-time-on-the-wall-clock",
        "with a free-running /clock the session's timeouts run on the wall clock",
        "tdavq_ros/nodes/planner.py",
        "wall=self._now if self.sim_time else time.monotonic,",
        "wall=time.monotonic,",
        (
            "test/test_robot_motion.py::"
            "test_on_a_slow_free_running_clock_timeouts_and_ticks_count_in_sim_time",
        ),
    ),
    Slip(
        "stall-on-any-motion",
        "a base sliding along the wall it pushes into reads as moving, so the move goes on "
        "(and the odometry drifts) until it times out",
        "tdavq_ros/training/motion/move.py",
        "            v = self.along()\n",
        "            v = self.speed()\n",
        ("test/test_drive.py::test_a_base_sliding_along_the_wall_it_pushes_into_is_blocked",),
    ),
    Slip(
        "uncertain-pose-taken",
        "a lost robot's pose (std above max_pose_std) reaches the learner",
        "tdavq_ros/training/input_gate.py",
        "if self.max_pose_std > 0.0 and not value[4] <= self.max_pose_std:",
        "if self.max_pose_std > 0.0 and value[4] > 10 * self.max_pose_std:",
        (
            "test/test_node_logic.py::"
            "test_gate_rejects_a_pose_whose_orientation_is_not_a_rotation_and_an_uncertain_one",
        ),
    ),
    # -- the scan at a move's start, the angle seam, the back-up, the halt rule (b585d7e,
    # 39cfdf1, 4d453ff, 428ae7c) ---------------------------------------------------------------
    Slip(
        "scan-not-turned-at-start",
        "before its first forward command a move reads the scan's beams in the world's frame: "
        "a differential base that turned to face a wall beyond stop_distance, within its "
        "radius of the move's end, drives into it",
        "tdavq_ros/training/motion/move.py",
        "return scan.ahead(self.path_heading() - self.yaw, lim.radius) <= end",
        "return scan.ahead(self.path_heading(), lim.radius) <= end",
        (
            "test/test_drive.py::"
            "test_a_differential_move_reads_its_scan_at_the_drive_start_and_while_it_drives",
        ),
    ),
    Slip(
        "turn-the-long-way",
        "a turn whose shorter way crosses +-pi goes the long way round (three quarter turns "
        "for one)",
        "tdavq_ros/training/motion/differential.py",
        "            err = wrap(self.face - self.yaw)\n",
        "            err = self.face - self.yaw\n",
        ("test/test_drive.py::test_a_turn_whose_shorter_way_crosses_the_seam_goes_that_way",),
    ),
    Slip(
        "reversing-on-the-raw-angle",
        "with allow_reversing a heading 0.64 rad away across the seam is judged behind (5.64 "
        "rad raw) and driven backwards",
        "tdavq_ros/training/motion/differential.py",
        "if lim.reverse and abs(wrap(heading - self.yaw)) > QUARTER:",
        "if lim.reverse and abs(heading - self.yaw) > QUARTER:",
        ("test/test_drive.py::test_allow_reversing_judges_the_wrapped_angle_not_the_raw_one",),
    ),
    Slip(
        "turn-progress-across-the-seam",
        "a wedged base whose yaw jitters across +-pi reads as turning a full turn a pose and "
        "is never turn_blocked: it sits until the timeout",
        "tdavq_ros/training/motion/differential.py",
        "self._turned += wrap(yaw - self.yaw)",
        "self._turned += yaw - self.yaw",
        (
            "test/test_drive.py::"
            "test_a_wedged_turn_whose_yaw_jitters_across_the_seam_is_blocked_on_time",
        ),
    ),
    Slip(
        "turn-time-of-a-move-ended-mid-turn",
        "a move that ends mid-turn (turn_blocked, a timeout) reports no turning time in "
        "~/decision, the motion status and a bag's summary",
        "tdavq_ros/training/motion/running.py",
        "turn = (t if m.turning else m.t_drive) - m.t0",
        "turn = m.t_drive - m.t0",
        ("test/test_drive.py::test_a_move_that_ends_mid_turn_reports_its_turning_time",),
    ),
    Slip(
        "back-up-home-by-distance",
        "a differential back-up is home only within 0.05 m of the start point, so a turn's "
        "sideways drift is pursued (reversing blind beside the start) until step_timeout",
        "tdavq_ros/training/motion/differential.py",
        "return x * self.lx + y * self.ly <= self.lim.slack",
        "return math.hypot(x, y) <= self.lim.slack",
        (
            "test/test_drive.py::"
            "test_a_differential_move_backs_up_what_it_drove_along_its_line_and_nothing_else",
        ),
    ),
    Slip(
        "back-up-from-the-drives-start",
        "an obstacle seen at a differential drive's start backs up the turn's drift, though "
        "the move drove nothing",
        "tdavq_ros/training/motion/differential.py",
        "            return OBSTACLE  # it drove nothing",
        "            return self._end(OBSTACLE, t)  # it drove nothing",
        (
            "test/test_drive.py::"
            "test_a_differential_move_backs_up_what_it_drove_along_its_line_and_nothing_else",
        ),
    ),
    Slip(
        "back-up-astray-goes-on",
        "a differential back-up that takes the robot farther from its start goes on driving "
        "blind for another step_timeout",
        "tdavq_ros/training/motion/differential.py",
        "return self.result if self.home() or self.astray() else self.timed_out(t)",
        "return self.result if self.home() else self.timed_out(t)",
        (
            "test/test_drive.py::"
            "test_a_back_up_that_takes_the_robot_farther_from_its_start_ends[differential]",
        ),
    ),
    Slip(
        "halt-counted-from-the-move",
        "the halt rule counts a differential move's turn as driving: a drive that has not yet "
        "got going after a slow turn is called blocked early",
        "tdavq_ros/training/motion/move.py",
        "        driven = t - self.t_win\n",
        "        driven = t - self.t0\n",
        (
            "test/test_drive.py::"
            "test_a_slow_turn_is_not_blocked_and_a_drive_into_a_wall_is_blocked_from_its_own_start",
        ),
    ),
    Slip(
        "halt-only-once-under-way",
        "a drive that never got going (pressed into a wall at a slant, creeping) is left to "
        "the stall window and the timeout, not called blocked after three halt_times",
        "tdavq_ros/training/motion/move.py",
        "if not (self.under_way or driven >= HALT_LAG * lim.halt * (1.0 - _EPS)):",
        "if not self.under_way:",
        ("test/test_drive.py::test_a_base_creeping_against_a_wall_is_blocked_not_timed_out",),
    ),
    Slip(
        "scan-beyond-the-end-stops",
        "a wall beyond the move's end, within stop_distance, stops the move short: a cell "
        "beside a wall is cut off",
        "tdavq_ros/training/motion/move.py",
        "return scan.ahead(heading - self.yaw, lim.radius) <= min(reach, end)",
        "return scan.ahead(heading - self.yaw, lim.radius) <= reach",
        (
            "test/test_drive.py::"
            "test_a_wall_beyond_the_moves_end_never_ends_it_whatever_stop_distance[0.4]",
        ),
    ),
    # -- the lattice, the map pose, the trial's start (4d453ff, 4ce7e2e, 428ae7c) -------------
    Slip(
        "lattice-at-the-corners",
        "lattice points at origin + step i, not half a step in: moves end on the cells' "
        "corners, not where the worlds and maps put their points",
        "tdavq_ros/training/motion/lattice.py",
        """        i = round((x - self.ox) / s - 0.5)
        j = round((y - self.oy) / s - 0.5)
        return self.ox + s * (i + 0.5), self.oy + s * (j + 0.5)""",
        """        i = round((x - self.ox) / s)
        j = round((y - self.oy) / s)
        return self.ox + s * i, self.oy + s * j""",
        ("test/test_drive.py::test_a_lattice_target_is_the_lattice_point_nearest_one_step_on",),
    ),
    Slip(
        "lattice-kept-off-it",
        "a trial put down off the last trial's lattice (a homing routine) keeps that lattice: "
        "its moves end on points it never started from",
        "tdavq_ros/training/online.py",
        "        return Lattice.through(start, self.step_m)",
        "        return self.lattice or Lattice.through(start, self.step_m)",
        (
            "test/test_online.py::"
            "test_a_trial_that_starts_off_the_last_ones_lattice_moves_on_its_own",
        ),
    ),
    Slip(
        "lattice-ignores-the-tasks",
        "a trial that starts a few centimetres off a point of the task's lattice moves on a "
        "lattice through its noisy start: a policy trained headless is read off its states",
        "tdavq_ros/training/online.py",
        "for lat in (self.home, self.lattice):",
        "for lat in (self.lattice,):",
        (
            "test/test_online.py::"
            "test_a_trial_that_starts_near_a_point_of_the_tasks_lattice_is_on_it_to_the_bit",
        ),
    ),
    Slip(
        "fix-applied-at-arrival",
        "a localiser's fix is composed with the odometry as it is now, not at the fix's stamp: "
        "the motion since the scan it used is lost from the map pose",
        "tdavq_ros/training/motion/poses.py",
        "        then = self.odom.at(stamp)\n",
        "        then = self.odom.poses[-1][1] if self.odom.poses else None\n",
        (
            "test/test_localization.py::"
            "test_the_map_pose_is_the_last_fix_composed_with_the_odometry_since_its_stamp",
        ),
    ),
    Slip(
        "travel-from-the-fixs-arrival",
        "map_pose_travel counts from a fix's arrival, not its stamp: the odometry since the "
        "scan it used is forgotten",
        "tdavq_ros/training/motion/poses.py",
        "        self.travel = math.hypot(now[0] - then[0], now[1] - then[1])\n",
        "        self.travel = 0.0\n",
        (
            "test/test_localization.py::"
            "test_a_fix_before_any_odometry_is_applied_with_the_first_and_travel_counts_from_a_fix",
        ),
    ),
    Slip(
        "relocalisation-learnt-as-a-bump",
        "a relocalisation jump is told to the learner as a blocked move (a TD step on a "
        "transition the robot never made)",
        "tdavq_ros/training/localization.py",
        '    u = ses.trainer.relocate(ses._observed(), ses.s.relocation_traces == "keep")',
        "    u = ses.trainer.observe(ses._observed(), True)",
        (
            "test/test_localization.py::"
            "test_a_relocalisation_ends_the_move_and_nothing_is_learnt_from_the_jump",
        ),
    ),
    Slip(
        "relocation-traces-ignored",
        "relocation_traces: keep is accepted and the traces are cleared at every jump anyway",
        "tdavq_ros/training/localization.py",
        '    u = ses.trainer.relocate(ses._observed(), ses.s.relocation_traces == "keep")',
        "    u = ses.trainer.relocate(ses._observed())",
        (
            "test/test_localization.py::"
            "test_a_relocalisation_keeps_or_clears_the_traces_as_relocation_traces_says",
        ),
    ),
    Slip(
        "relocate-clears-kept-traces",
        "the learner clears its eligibility traces at a jump even when told to keep them",
        "tdavq_ros/core/learner.py",
        "        if not keep_traces:\n            self._clear_traces()",
        "        self._clear_traces()",
        (
            "test/test_core_contracts.py::"
            "test_a_relocation_learns_nothing_and_clears_or_keeps_the_traces",
        ),
    ),
    Slip(
        "jump-judged-by-the-travel-limit",
        "a localiser's jump is compared with map_pose_travel (1 m), not relocalization_jump "
        "(0.15 m): a 0.3 m relocalisation is taken as a correction and the move goes on",
        "tdavq_ros/training/localization.py",
        "        if jump > self.jump_limit:\n",
        "        if jump > self.travel_limit:\n",
        (
            "test/test_localization.py::"
            "test_a_relocalisation_is_a_jump_over_the_limit_and_a_lost_localiser_"
            "is_travel_over_its",
        ),
    ),
    Slip(
        "map-pose-not-latched",
        "the planner subscribes to map_pose as to a sensor (volatile): AMCL's latched pose, "
        "sent before the planner was up, never arrives and the robot stands",
        "tdavq_ros/nodes/planner.py",
        'q = ros_io.LATCHED_QOS if name == "map_pose" else qos',
        "q = qos",
        (
            "test/test_lifecycle.py::"
            "test_a_localiser_that_speaks_as_nav2_amcl_does_never_holds_the_robot",
        ),
    ),
    Slip(
        "map-pose-timed-out-like-a-sensor",
        "the localiser is judged silent by input_timeout like a sensor: AMCL says nothing while "
        "the robot stands, so the robot stands for want of a fix that only motion brings",
        "tdavq_ros/training/online.py",
        "(self.loc.loc.map_odom is None or self.loc.lost()):",
        "(self.loc.loc.map_odom is None or self.loc.lost()\n"
        '                                  or wall - self.heard.get("map_pose", -1e9)'
        " > self.s.input_timeout):",
        (
            "test/test_lifecycle.py::"
            "test_a_localiser_that_speaks_as_nav2_amcl_does_never_holds_the_robot",
        ),
    ),
    Slip(
        "trial-on-a-pose-in-flight",
        "a trial starts on a pose stamped after the reset began, not after it ended: a pose in "
        "flight when the reset answered starts it where the last trial ended",
        "tdavq_ros/training/online.py",
        "self.start_after = stamp + (self.wall() - wall)",
        "self.start_after = stamp",
        (
            "test/test_online.py::"
            "test_a_pose_in_flight_when_the_reset_answers_does_not_start_the_next_trial",
        ),
    ),
    # -- a map as the room (017c9da, 4ce7e2e, 4d453ff) ------------------------------------------
    Slip(
        "map-negate-ignored",
        "a map with negate: 1 is read as if negate were 0: its walls are free and its free "
        "space walls",
        "tdavq_ros/training/maps.py",
        "    occ = shade if negate else 1.0 - shade\n",
        "    occ = 1.0 - shade\n",
        ("test/test_maps.py::test_a_grey_map_is_read_pixel_by_pixel_as_map_io_reads_it[1]",),
    ),
    Slip(
        "map-no-unknown-band",
        "a map_server map's cells between free_thresh and occupied_thresh are read as free, "
        "not unknown (so not walls)",
        "tdavq_ros/training/maps.py",
        "        data[occ < free_t] = FREE\n",
        "        data[occ <= occ_t] = FREE\n",
        ("test/test_maps.py::test_a_grey_map_is_read_pixel_by_pixel_as_map_io_reads_it[0]",),
    ),
    Slip(
        "map-unknown-free-by-default",
        "a map's unknown cells are free unless asked otherwise: the robot is sent where the "
        "map does not know",
        "sim_bridge/params.py",
        """        "wall", "world: map: the map's unknown cells are walls""",
        """        "free", "world: map: the map's unknown cells are walls""",
        ("test/test_maps.py::test_unknown_cells_are_walls_by_default_and_free_when_asked",),
    ),
    Slip(
        "map-yaw-accepted",
        "a map whose origin has a yaw is accepted and its walls laid along the axes, not "
        "refused by name",
        "tdavq_ros/training/maps.py",
        "    if origin[2] != 0.0:\n",
        "    if False:\n",
        (
            "test/test_maps.py::test_a_bad_map_file_is_refused_naming_the_problem"
            "[change6-origin yaw 0.3 is not supported]",
        ),
    ),
    Slip(
        "map-fit-window-short",
        "a map world looks one cell short for the walls around a robot: a base 0.12 m from a "
        "wall's face (radius 0.125) is judged to fit",
        "sim_bridge/map_world.py",
        "        k = int(rad / s) + 1\n",
        "        k = int(rad / s)\n",
        (
            "test/test_maps.py::"
            "test_where_a_round_robot_fits_is_judged_against_the_wall_squares_exactly",
        ),
    ),
    # -- a checkpoint deployed (017c9da, 39cfdf1) ----------------------------------------------
    Slip(
        "budget-from-trial-zero",
        "a checkpoint's budget counts from trial 0, not its own trial: deployed at trial 6 "
        "with max_trials 4 it has nothing to do",
        "tdavq_ros/training/start.py",
        "start = agent.trial - log.rows  # where this run began",
        "start = 0  # where this run began",
        (
            "test/test_online.py::"
            "test_a_checkpoint_goes_on_learning_for_a_budget_counted_from_its_trial",
        ),
    ),
    Slip(
        "budget-restarts-on-resume",
        "a deployment killed and resumed gets its whole budget again from where it was killed",
        "tdavq_ros/training/start.py",
        "start = agent.trial - log.rows  # where this run began",
        "start = agent.trial  # where this run began",
        ("test/test_online.py::test_a_resumed_deployment_keeps_its_budget_from_where_it_began",),
    ),
    Slip(
        "evaluate-still-learns",
        "evaluate: true drives greedily but the TD updates go on: the policy under evaluation "
        "changes",
        "tdavq_ros/training/start.py",
        """    if hasattr(agent, "frozen"):
        agent.frozen = s.evaluate
""",
        "",
        ("test/test_online.py::test_epsilon_for_fine_tuning_and_evaluation_that_learns_nothing",),
    ),
    Slip(
        "differing-values-swapped",
        "the log names a differing learner setting with the task file's value as the "
        "checkpoint's and the checkpoint's as the task file's",
        "tdavq_ros/training/start.py",
        'return [f"{k} {a[k]} (task file {b.get(k)})"',
        'return [f"{k} {b.get(k)} (task file {a[k]})"',
        (
            "test/test_online.py::"
            "test_a_checkpoint_brings_its_own_learner_settings_and_the_log_names_those_that_differ",
        ),
    ),
    # -- bags, the loop's clock, the sim's base (5b5a350, 617b692) -----------------------------
    Slip(
        "pose-topic-by-a-suffix",
        "a bag's pose topic is matched by a bare suffix: /goal_pose or /amcl_pose is read as "
        "the pose, not /odom",
        "tdavq_ros/bags/analysis.py",
        'and (c.topic == name or c.topic.endswith("/" + name.strip("/")))]',
        'and (c.topic == name or c.topic.endswith(name.strip("/")))]',
        (
            "test/test_bags.py::"
            "test_the_pose_topic_is_chosen_by_its_exact_name_never_a_suffix_"
            "and_the_busiest_is_busiest",
        ),
    ),
    Slip(
        "pose-topic-busiest-is-the-first",
        "with no name to go by, a bag's pose is read from its first pose topic, not its busiest",
        "tdavq_ros/bags/analysis.py",
        'return max(typed, key=lambda c: c.msgcount), f"the busiest of {len(typed)}"',
        'return typed[0], f"the busiest of {len(typed)}"',
        (
            "test/test_bags.py::"
            "test_the_pose_topic_is_chosen_by_its_exact_name_never_a_suffix_"
            "and_the_busiest_is_busiest",
        ),
    ),
    Slip(
        "free-running-loop-on-the-wall-clock",
        "on a free-running /clock the control loop's missed ticks are counted on the wall "
        "clock: a loop that falls behind in sim time shows none",
        "tdavq_ros/training/online.py",
        "self.stats = LoopStats(lockstep, clock=wall) if sim_time else LoopStats(lockstep)",
        "self.stats = LoopStats(lockstep)",
        (
            "test/test_online_status.py::"
            "test_a_loop_on_a_free_running_clock_that_falls_behind_is_counted_at_its_level",
        ),
    ),
    Slip(
        "odometry-heading-without-slip",
        "the differential sim base's encoders count the true turn: its odometry heading never "
        "drifts with wheel slip",
        "sim_bridge/diff_base.py",
        "            dth = turn / (1.0 + e_w)\n",
        "            dth = turn\n",
        ("test/test_dynamics.py::test_wheel_slip_makes_the_odometry_heading_drift_as_configured",),
    ),
]


def _tree() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    return [f for f in out.splitlines() if (ROOT / f).is_file()]


def plant(slip: Slip, clean: bool = False) -> Path:
    """A fresh copy of the tree with the slip in it (``clean``: without it)."""
    dst = WORK / slip.name
    if dst.exists():
        shutil.rmtree(dst)
    for f in _tree():
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst / f)
    target = dst / slip.path
    text = target.read_text()
    if text.count(slip.old) != 1:
        raise SystemExit(f"{slip.name}: {slip.path} no longer holds the planted text once; "
                         f"update the slip to the code")  # fmt: skip
    if not clean:
        target.write_text(text.replace(slip.old, slip.new))
    return dst


def run(slip: Slip, clean: bool = False) -> tuple[str, float, str]:
    """(verdict, seconds, pytest's last lines) for the slip's tests in its copy: ``caught``
    when they ran and failed (pytest's exit code 1), ``SURVIVED`` when they passed, ``ERROR``
    for anything else (a node id no longer in the suite, a collection error: exit codes 2-5),
    which says nothing about the slip and so is never counted as caught. ``clean``: the same
    tests in a copy without the slip, which must pass (``passes``, else ``FAILS``)."""
    t0 = time.monotonic()
    if not slip.tests:  # pytest with no node id would run the whole suite
        return "ERROR", 0.0, "no tests named"
    dst = plant(slip, clean)
    env = dict(os.environ, PYTHONPATH=str(dst), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                        *slip.tests], cwd=dst, env=env, capture_output=True, text=True)  # fmt: skip
    shutil.rmtree(dst, ignore_errors=True)
    verdicts = {0: "passes", 1: "FAILS"} if clean else {0: "SURVIVED", 1: "caught"}
    verdict = verdicts.get(r.returncode, "ERROR")
    tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-5:])
    return verdict, time.monotonic() - t0, tail


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="slips to plant (default: all)")
    ap.add_argument("--list", action="store_true", help="list the slips and their tests")
    ap.add_argument("--clean", action="store_true",
                    help="run each slip's tests without the slip: they must pass")  # fmt: skip
    args = ap.parse_args()
    unknown = set(args.names) - {s.name for s in SLIPS}
    if unknown:
        ap.error(f"no such slip: {', '.join(sorted(unknown))}")
    slips = [s for s in SLIPS if not args.names or s.name in args.names]
    if args.list:
        for s in slips:
            print(f"{s.name}: {s.what}\n  {s.path}; caught by {', '.join(s.tests)}")
        return 0
    want = "passes" if args.clean else "caught"
    missed = []
    for s in slips:
        verdict, secs, tail = run(s, args.clean)
        print(f"{verdict:<8} {s.name:<36} {secs:6.1f} s  {s.what}", flush=True)
        if verdict in ("ERROR", "FAILS"):
            print("  " + tail.replace("\n", "\n  "), flush=True)
        if verdict != want:
            missed.append(s.name)
    print(f"{len(slips) - len(missed)} of {len(slips)} {want}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
