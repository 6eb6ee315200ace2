"""One run of the planner against the wheeled driver (``wheeled_driver.py``): both as real
processes on a domain of their own, the planner connected as a TurtleBot3 user connects one
(``/odom``, ``/cmd_vel`` as Twist, ``/scan``, ``/amcl_pose``, the homing service). Used by the
tests (``test_wheeled.py``) and the benchmark's wheeled rows (``bench/bench_dynamics.py``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from wheeled_driver import ROOMS, room_task, shortest_path  # noqa: E402

from tdavq_ros.training.trial_log import read_metrics  # noqa: E402

BIN = Path(sys.executable).parent
#: the remaps of a TurtleBot3 user's planner
REMAPS = ("cmd_vel:=/cmd_vel", "pose:=/odom", "range:=/scan", "map_pose:=/amcl_pose")
#: the sensor set-ups the tests and the benchmark's rows run (driver arguments, planner
#: parameters): a 360-beam laser at 5 Hz with 1 cm of noise, and the planner's settings for it
LASER = ("--laser-hz", "5", "--beams", "360", "--laser-noise", "0.01")
SCAN = {"stop_distance": 0.25, "robot_radius": 0.125, "approach_velocity_scaling_dist": 0.2}
#: the planner beside AMCL: the odometry on pose, the localiser on map_pose, in the map frame
AMCL_PLANNER = {**SCAN, "map_pose": True, "frame_id": "map", "odom_frame": "odom",
                "max_pose_std": 0.3}  # fmt: skip


def amcl(start: float, jump_every: int) -> tuple[str, ...]:
    """The driver's AMCL as nav2_amcl publishes (its --amcl): latched ``start`` s of sim time
    after the driver's start, then on 0.25 m or 0.2 rad of motion; beside the laser, with
    odometry from its own origin and 2 % wheel slip, and a relocalisation jump of 0.3 m every
    ``jump_every``-th fix, each way."""
    return (*LASER, "--amcl", "--amcl-start", f"{start:g}", "--odom-origin", "--slip", "0.02",
            "--amcl-jump", "0.3", "--amcl-jump-every", str(jump_every))  # fmt: skip


@dataclass
class Run:
    """What a run left: the trial log, the driver's counts, the planner's log and exit code."""

    metrics: dict[str, np.ndarray]
    stats: dict[str, Any]
    log: str
    code: int | None
    wall: float
    room: str = "tb3"
    shortest: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def steps(self) -> np.ndarray:
        return np.asarray(self.metrics["steps"], dtype=float)

    @property
    def success(self) -> np.ndarray:
        return np.asarray(self.metrics["success"], dtype=float)

    def last(self, n: int) -> dict[str, float]:
        """The last ``n`` trials: success, and decisions over the shortest lattice path summed
        over those that succeeded (their starts from the driver: the same for every run of a
        seed)."""
        ok = self.success[-n:] > 0
        sp = self.shortest[: len(self.steps)][-n:]
        ratio = float(self.steps[-n:][ok].sum() / sp[ok].sum()) if ok.any() else float("nan")
        return {"success": float(self.success[-n:].mean()), "path_ratio": ratio}

    @property
    def contact_share(self) -> float:
        """The share of physics steps (time) the base touched a wall."""
        return self.stats["contact_steps"] / max(self.stats["steps"], 1)

    @property
    def contacts_per_100(self) -> float:
        """Contacts begun per 100 decisions."""
        return 100.0 * self.stats["contacts"] / max(float(self.steps.sum()), 1.0)


def run(
    out: Path,
    domain: int,
    *,
    room: str = "tb3",
    trials: int = 80,
    seed: int = 0,
    rtf: float = 4.0,
    driver: tuple[str, ...] = (),
    planner: dict[str, Any] | None = None,
    learner: dict[str, Any] | None = None,
    timeout: float = 3600.0,
    planner_first: float = 0.0,
) -> Run:
    """Start the driver and the planner (``planner``, ``learner``: its task file's keys added
    or replaced;
    ``planner_first`` s: the planner starts that long before the driver), wait until the
    planner has done ``trials`` trials (or ``timeout`` s), stop both, read what they left."""
    out.mkdir(parents=True, exist_ok=True)
    task = out / "task.yaml"
    task.write_text(room_task(room, learner, **(planner or {})))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")  # fmt: skip
    stats = out / "stats.json"
    pl_args = [
        str(BIN / "planner"),
        "--ros-args",
        "--params-file",
        str(task),
        "-p",
        f"task_file:={task}",
        "-p",
        f"save_path:={out / 'ck.npz'}",
        "-p",
        f"max_trials:={trials}",
        "-p",
        "exit_when_done:=true",
        "-p",
        f"seed:={seed}",
    ]
    for r in REMAPS:
        pl_args += ["-r", r]  # fmt: skip
    drv_args = [str(BIN / "python"), str(HERE / "wheeled_driver.py"), "--room", room, "--rtf",
                str(rtf), "--seed", str(seed), "--stats", str(stats), *driver]  # fmt: skip
    logs = [open(out / "planner.log", "w"), open(out / "driver.log", "w")]
    t0 = time.monotonic()
    procs: list[subprocess.Popen] = []
    try:
        if planner_first > 0.0:
            procs.append(subprocess.Popen(pl_args, env=env, stdout=logs[0],
                                          stderr=subprocess.STDOUT))  # fmt: skip
            time.sleep(planner_first)
        procs.append(subprocess.Popen(drv_args, env=env, stdout=logs[1], stderr=subprocess.STDOUT))
        if planner_first <= 0.0:
            procs.append(subprocess.Popen(pl_args, env=env, stdout=logs[0],
                                          stderr=subprocess.STDOUT))  # fmt: skip
        pl = procs[0] if planner_first > 0.0 else procs[1]
        try:
            pl.wait(timeout)
        except subprocess.TimeoutExpired:
            pass
    finally:
        wall = time.monotonic() - t0
        for p in reversed(procs):  # the planner first (a last stop), then the driver
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
        for f in logs:
            f.close()
    st = json.loads(stats.read_text()) if stats.exists() else {}
    log_path = out / "ck.trials.csv"
    m = read_metrics(log_path) if log_path.exists() else {"steps": [], "success": []}
    C = ROOMS[room].cell
    cells = [
        (round(x / C - 0.5) + 0.5, round(y / C - 0.5) + 0.5) for x, y, _ in st.get("starts", [])
    ]
    short = np.array([shortest_path(room, c) for c in cells], dtype=float)
    return Run(m, st, (out / "planner.log").read_text(), pl.returncode, wall, room, short)
