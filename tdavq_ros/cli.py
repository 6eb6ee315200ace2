"""`tdavq`: the command-line tool (train, experiment, reproduce, analyze, demo)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence


def _not_yet(name: str, issue: int) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        print(
            f"tdavq {name}: not implemented in this build yet (tracked as issue {issue})",
            file=sys.stderr,
        )
        return 2

    return run


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tdavq",
        description="TD-AVQ: learn robot motion policies with adaptive state-space partitioning.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    t = sub.add_parser("train", help="one training run (headless, full speed)")
    t.add_argument("config", help="task parameter file (config/*.yaml) or a built-in task name")
    t.add_argument("--trials", type=int, help="number of trials (default: from the config)")
    t.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    t.add_argument("--out", default=None, help="output folder (default: runs/<task>-s<seed>)")
    t.add_argument("--resume", default=None, help="checkpoint (.npz) to continue from")
    t.set_defaults(run=_not_yet("train", 4))

    e = sub.add_parser("experiment", help="one of the paper's experiments over several seeds")
    e.add_argument("name", help="fig5, fig6, grid-maze, peg, grid-peg, peers")
    e.add_argument("--seeds", type=int, default=10, help="number of seeds (default: 10)")
    e.add_argument("--jobs", type=int, default=None, help="parallel processes (default: cores)")
    e.add_argument("--out", default=None, help="output folder")
    e.add_argument("--quick", action="store_true", help="few trials: a smoke run")
    e.set_defaults(run=_not_yet("experiment", 4))

    r = sub.add_parser("reproduce", help="run every experiment and write REPORT.md")
    r.add_argument("--seeds", type=int, default=10, help="number of seeds (default: 10)")
    r.add_argument("--jobs", type=int, default=None, help="parallel processes (default: cores)")
    r.add_argument("--out", default=None, help="output folder")
    r.add_argument("--quick", action="store_true", help="few trials: a smoke run")
    r.set_defaults(run=_not_yet("reproduce", 4))

    a = sub.add_parser("analyze", help="figures and a summary from a recorded rosbag")
    a.add_argument("bag", help="rosbag2 directory")
    a.add_argument("--out", default=None, help="output folder (default: <bag>_analysis)")
    a.set_defaults(run=_not_yet("analyze", 6))

    d = sub.add_parser("demo", help="the main job: sim + planner as ROS processes")
    d.add_argument("--task", default="open_maze", help="task name (default: open_maze)")
    d.add_argument("--trials", type=int, default=None, help="number of trials")
    d.add_argument("--out", default=None, help="output folder")
    d.set_defaults(run=_not_yet("demo", 5))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
