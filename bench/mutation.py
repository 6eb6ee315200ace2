"""Mutation testing by area: ``python bench/mutation.py [AREA ...] [--jobs N]`` (``make mutation``).

Each area is a set of modules and the in-process tests that guard them. An area runs in a copy
of the working tree of its own (``.mutation/<area>/``, git-ignored), so areas
can run one after another or side by side and a run never touches the checkout. mutmut's own
per-function test selection keeps each mutant's run to the tests that call the mutated code.

The score of an area is killed / (tested - equivalent): a run stopped early leaves mutants
"not checked", counted apart. Equivalent mutants (no test can tell them
from the original) are listed with the reason in ``bench/mutation_equivalent.txt``, one
``mutant-name  reason`` per line, for every area; mutant names follow the code, so they are
re-reviewed after edits. ``--score-only`` prints the scores of the last runs without running.

Tests that start real processes are left out of the selection: a subprocess imports the
installed package, not the mutated copy, so it could only ever report "survived".
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EQUIVALENT = ROOT / "bench" / "mutation_equivalent.txt"
TARGET = 0.90
MUTMUT = str(Path(sys.executable).parent / "mutmut")
#: what an area's copy of the tree holds beside the mutated sources (tests read docs/ too)
COPIED = ("config/", "test/", "tdavq_ros/", "sim_bridge/", "bench/", "docs/", "README.md")


@dataclass(frozen=True)
class Area:
    mutate: tuple[str, ...]  # globs of the files mutated (mutmut's only_mutate)
    tests: tuple[str, ...]  # pytest selection
    #: functions (mutant-name prefixes) whose tests start real processes, with where they are
    #: tested: their mutants are counted apart, not as killed or survived
    outside: tuple[tuple[str, str], ...] = ()


AREAS: dict[str, Area] = {
    "core": Area(
        ("tdavq_ros/core/*",),
        (
            "test/test_core_fig3.py",
            "test/test_core_properties.py",
            "test/test_core_errors.py",
            "test/test_core_edges.py",
            "test/test_core_options.py",
            "test/test_core_contracts.py",
            "test/test_tiles.py",
            "test/test_trainer.py",
            "test/test_node_logic.py",
            "test/test_settings.py",
        ),
    ),
    "node_logic": Area(
        ("tdavq_ros/training/input_gate.py", "tdavq_ros/training/reset_loop.py"),
        ("test/test_node_logic.py", "test/test_online.py"),
    ),
    "training": Area(
        (
            "tdavq_ros/training/trainer.py",
            "tdavq_ros/training/tasks.py",
            "tdavq_ros/training/autosave.py",
            "tdavq_ros/training/trial_log.py",
            "tdavq_ros/training/online.py",
            "tdavq_ros/training/trial_cycle.py",
            "tdavq_ros/training/run_config.py",
            "tdavq_ros/training/motion/running.py",
        ),
        (
            "test/test_trainer.py",
            "test/test_training.py",
            "test/test_online.py",
            "test/test_motion.py",
            "test/test_settings.py",
            "test/test_node_logic.py",
        ),
    ),
    "status": Area(
        ("tdavq_ros/training/online_status.py",),
        ("test/test_online_status.py", "test/test_online.py", "test/test_node_logic.py"),
    ),
    "motion": Area(
        (
            "tdavq_ros/training/motion/move.py",
            "tdavq_ros/training/motion/differential.py",
            "tdavq_ros/training/motion/scan.py",
            "tdavq_ros/training/motion/lattice.py",
            "tdavq_ros/training/motion/poses.py",
            "tdavq_ros/nodes/inputs.py",
        ),
        (
            "test/test_drive.py",
            "test/test_motion.py",
            "test/test_online.py",
            "test/test_localization.py",
            "test/test_ros_inputs.py",
        ),
    ),
    "rooms": Area(  # a user's own room and a localiser that speaks on motion
        (
            "tdavq_ros/training/maps.py",
            "tdavq_ros/training/localization.py",
            "tdavq_ros/training/online_settings.py",
            "tdavq_ros/training/start.py",
            "sim_bridge/map_world.py",
        ),
        (
            "test/test_maps.py",
            "test/test_localization.py",
            "test/test_online.py",
            "test/test_settings.py",
        ),
    ),
    "experiments": Area(
        (
            "tdavq_ros/experiments/backend.py",
            "tdavq_ros/experiments/runs.py",
            "tdavq_ros/experiments/report.py",
            "tdavq_ros/experiments/sweep.py",
        ),
        (
            "test/test_report.py",
            "test/test_experiments.py::test_the_reports_per_seed_statistics_are_the_median_and_range",
        ),
        outside=(
            ("tdavq_ros.experiments.backend.x__ray_", "test_backend.py, against a real local Ray"),
            ("tdavq_ros.experiments.backend.x_ray_init_", "test_backend.py, a real local Ray"),
        ),
    ),
    "bags": Area(
        ("tdavq_ros/bags/analysis.py", "tdavq_ros/bags/layouts.py"),
        ("test/test_bags.py",),
    ),
    "worlds": Area(
        (
            "sim_bridge/maze.py",
            "sim_bridge/peg.py",
            "sim_bridge/raster.py",
            "sim_bridge/dynamics.py",
            "sim_bridge/diff_base.py",
        ),
        ("test/test_worlds.py", "test/test_world_geometry.py", "test/test_dynamics.py"),
    ),
}


def _tracked_files() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return [f for f in out.splitlines() if (ROOT / f).is_file()]


def _config(area: Area) -> str:
    def lines(key: str, values: tuple[str, ...]) -> str:
        return f"{key}=" + "\n  ".join(values)

    return "\n".join(
        [
            "[mutmut]",
            "source_paths=tdavq_ros/\n  sim_bridge/",
            lines("only_mutate", area.mutate),
            lines("pytest_add_cli_args_test_selection", area.tests),
            lines("also_copy", COPIED),
            "",
        ]
    )


def workdir(name: str) -> Path:
    return ROOT / ".mutation" / name


def prepare(name: str) -> Path:
    """A fresh copy of the working tree with the area's mutmut configuration."""
    wd = workdir(name)
    shutil.rmtree(wd, ignore_errors=True)
    for f in _tracked_files():
        dst = wd / f
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst)
    (wd / "setup.cfg").write_text(_config(AREAS[name]))
    return wd


def equivalent() -> dict[str, str]:
    out: dict[str, str] = {}
    for line in EQUIVALENT.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            mutant, _, why = line.strip().partition(" ")
            out[mutant] = why.strip()
    return out


def status(wd: Path) -> dict[str, str]:
    out = subprocess.run(
        [MUTMUT, "results", "--all", "true"], cwd=wd, capture_output=True, text=True
    ).stdout
    result = {}
    for line in out.splitlines():
        mutant, sep, state = line.strip().rpartition(": ")
        if sep:
            result[mutant] = state
    return result


#: mutmut states that count as detected: the tests failed, ran past mutmut's time limit (a
#: mutant that makes a wait or a loop endless; the unmutated tests finish in time), or their
#: process died of a segmentation fault (a mutant that writes past an array's end)
DETECTED = ("killed", "timeout", "segfault")


def score(states: dict[str, str], eq: dict[str, str]) -> tuple[int, int, list[str]]:
    """(killed, non-equivalent, survivors) of one area, over the mutants tested (a run stopped
    early leaves the rest "not checked": they are counted apart, not as survivors); a timeout
    or a segfault counts as killed."""
    considered = [m for m in states if m not in eq and states[m] != "not checked"]
    killed = sum(states[m] in DETECTED for m in considered)
    survivors = [m for m in considered if states[m] not in DETECTED]
    return killed, len(considered), survivors


def report(name: str, eq: dict[str, str], seconds: float | None) -> float:
    wd = workdir(name)
    if not (wd / "mutants").is_dir():
        print(f"{name}: not run (python bench/mutation.py {name})")
        return float("nan")
    states = status(wd)
    apart = [m for m in states if any(m.startswith(f) for f, _ in AREAS[name].outside)]
    for m in apart:
        del states[m]
    killed, considered, survivors = score(states, eq)
    counts = Counter(states.values())
    frac = killed / considered if considered else float("nan")
    took = f" in {seconds / 60:.1f} min" if seconds is not None else ""
    unchecked = counts.get("not checked", 0)
    if unchecked:
        took += f", {unchecked} of {len(states)} not yet tested (a run stopped early)"
    print(
        f"{name}: {killed}/{considered} = {frac:.1%} of the non-equivalent mutants killed{took} "
        f"({len(states)} mutants: "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        + f"; {sum(m in eq for m in states)} equivalent)"
    )
    for prefix, where in AREAS[name].outside:
        n = sum(m.startswith(prefix) for m in apart)
        print(f"  {n} mutants of {prefix.rstrip('_')} counted apart: tested in {where}")
    for m in survivors:
        print(f"  {states[m]}: {m}   (cd .mutation/{name} && mutmut show {m})")
    return frac


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("areas", nargs="*", help=f"of {', '.join(AREAS)} (default: all)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="mutmut workers")
    ap.add_argument("--score-only", action="store_true", help="score the last runs only")
    args = ap.parse_args(argv)
    names = args.areas or list(AREAS)
    unknown = [n for n in names if n not in AREAS]
    if unknown:
        ap.error(f"unknown area {', '.join(map(repr, unknown))}: the areas are {', '.join(AREAS)}")
    eq = equivalent()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    took: dict[str, float] = {}
    if not args.score_only:
        for name in names:
            wd = prepare(name)
            print(f"{name}: mutmut in .mutation/{name}/ (its log: mutmut.log there)", flush=True)
            t0 = time.monotonic()
            with open(wd / "mutmut.log", "w") as log:
                subprocess.run(
                    [MUTMUT, "run", "--max-children", str(args.jobs)],
                    cwd=wd,
                    env=env,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                )
            took[name] = time.monotonic() - t0
    low = [n for n in names if not report(n, eq, took.get(n)) >= TARGET]
    if low:
        print(f"below {TARGET:.0%}: {', '.join(low)}")
    return 1 if low else 0


if __name__ == "__main__":
    sys.exit(main())
