"""Planted slips: behaviour changes a robot user would meet, each with the tests that must fail.

    python bench/planted_slips.py [NAME ...] [--list]

mutmut's operators change one token; these are the slips a person makes (a guard dropped, the
wrong outcome compared, a default left in), found by planting them one at a time and running
the whole suite. Each is kept here with the tests that catch it, so a later change can be
checked against the set: every slip is planted in a copy of the working tree of its own
(``.mutation/slips/``, git-ignored; the checkout is never touched), the named tests run there
(real processes too: ``PYTHONPATH`` points them at the copy), and a slip that no test catches is
printed as SURVIVED. Exit code 1 if any survives.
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
            "test_a_realistic_base_in_real_time_stops_within_cmd_timeout_of_a_silent_planner",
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
        "if t - self.t_drive >= lim.stall_time * (1.0 - _EPS):",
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
        "the scan's beams are read in the world's frame, not turned by the base's yaw",
        "tdavq_ros/training/motion/move.py",
        "return scan.ahead(self.travel() - self.yaw, lim.radius) <= lim.stop_at",
        "return scan.ahead(self.travel(), lim.radius) <= lim.stop_at",
        (
            "test/test_drive.py::"
            "test_a_move_stops_before_a_wall_its_scan_shows_and_starts_none_into_one",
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
]


def _tree() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    return [f for f in out.splitlines() if (ROOT / f).is_file()]


def plant(slip: Slip) -> Path:
    """A fresh copy of the tree with the slip in it."""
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
    target.write_text(text.replace(slip.old, slip.new))
    return dst


def run(slip: Slip) -> tuple[bool, float]:
    """(caught, seconds): the slip's tests fail in its copy."""
    t0 = time.monotonic()
    dst = plant(slip)
    env = dict(os.environ, PYTHONPATH=str(dst), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                        *slip.tests], cwd=dst, env=env, capture_output=True, text=True)  # fmt: skip
    shutil.rmtree(dst, ignore_errors=True)
    return r.returncode != 0, time.monotonic() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="slips to plant (default: all)")
    ap.add_argument("--list", action="store_true", help="list the slips and their tests")
    args = ap.parse_args()
    slips = [s for s in SLIPS if not args.names or s.name in args.names]
    if args.list:
        for s in slips:
            print(f"{s.name}: {s.what}\n  {s.path}; caught by {', '.join(s.tests)}")
        return 0
    survived = []
    for s in slips:
        caught, secs = run(s)
        print(
            f"{'caught  ' if caught else 'SURVIVED'} {s.name:<32} {secs:6.1f} s  {s.what}",
            flush=True,
        )
        if not caught:
            survived.append(s.name)
    print(f"{len(slips) - len(survived)} of {len(slips)} caught")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
