"""`tdavq`: the command-line tool (train, experiment, reproduce, analyze, demo)."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tdavq_ros.core import schema
from tdavq_ros.experiments.backend import BACKENDS
from tdavq_ros.training.settings import PlannerSettings


def _train(args: argparse.Namespace) -> int:
    from tdavq_ros.experiments.runs import train_command

    print(train_command(args.config, args.trials, args.seed, args.out, args.resume,
                        args.save_every))  # fmt: skip
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from tdavq_ros.bags.analysis import analyze

    out = analyze(args.bag, args.out, args.pose_topic, args.cmd_topic)
    print((out / "summary.md").read_text())
    print(f"figures and summary in {out}/")
    return 0


def _map(args: argparse.Namespace) -> int:
    from tdavq_ros.training.maps import load_map, preview, save_map

    if args.action == "save":
        if args.bag:
            from tdavq_ros.bags.maps import map_from_bag

            m = map_from_bag(args.bag, args.topic)
        else:
            from tdavq_ros.nodes.map_topic import map_from_topic

            m = map_from_topic(args.topic or "/map", args.timeout)
        out = save_map(m, args.path)
        print(f"{m.source}: {m.shape[1]} x {m.shape[0]} cells of {m.resolution:g} m -> {out}")
        return 0
    m = load_map(args.path)
    (x0, y0, x1, y1), (rows, cols) = m.bounds, m.shape
    png = Path(args.png or Path(args.path).with_suffix(".preview.png"))
    n = preview(m, png, args.step, args.radius)
    walls = int(m.walls().sum())
    print(f"{args.path}: {cols} x {rows} cells of {m.resolution:g} m, [{x0:g}, {y0:g}, {x1:g}, "
          f"{y1:g}] m; {walls} wall cells (unknown included) in {len(m.boxes())} boxes; "
          f"{n} lattice points of {args.step:g} m where a robot of radius {args.radius:g} m "
          f"fits; picture {png}")  # fmt: skip
    return 0


def _demo(args: argparse.Namespace) -> int:
    from tdavq_ros.nodes.demo import run_demo

    return run_demo(args.task, args.trials, args.out, not args.no_record, executor=args.executor)


def _experiment(args: argparse.Namespace) -> int:
    from tdavq_ros.experiments.paper import run_experiment
    from tdavq_ros.experiments.report import write

    out = Path(args.out or f"runs/{args.name}")
    if args.name == "merging":
        from tdavq_ros.experiments.merging import run_merging

        rep = run_merging(args.seeds, out, jobs=args.jobs, backend=args.backend,
                          address=args.address, resume=args.resume, quick=args.quick)  # fmt: skip
        print(f"merging: tables in {rep}")
        return 0
    if args.name in ("peers", "ablation"):
        from tdavq_ros.experiments.peers import parse_overrides, parse_trials, run_peers

        tasks = [t.strip() for t in args.tasks.split(",")] if args.tasks else None
        rep = run_peers(
            args.seeds,
            out,
            tasks,
            jobs=args.jobs,
            quick=args.quick,
            trials=parse_trials(args.trials),
            dqn_share=args.dqn_share,
            resume=args.resume,
            learners=[n.strip() for n in args.learners.split(",")] if args.learners else None,
            overrides=parse_overrides(args.set),
            backend=args.backend,
            address=args.address,
            lineup=args.name,
        )
        print(f"{args.name}: table in {rep}")
        return 0
    s = run_experiment(
        args.name,
        args.seeds,
        out,
        jobs=args.jobs,
        quick=args.quick,
        backend=args.backend,
        address=args.address,
        resume=args.resume,
    )
    rep = write(out, {args.name: s}, s["wall_s"], args.seeds, args.quick, dirs={args.name: "."})
    print(
        f"{args.name}: {len(s['runs'])} runs in {s['wall_s'] / 60:.1f} min; figures in "
        f"{out}/, table in {rep}"
    )
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from tdavq_ros.experiments.paper import EXPERIMENTS, run_experiment
    from tdavq_ros.experiments.report import load_summaries, write

    out = Path(args.out or "runs/reproduce")
    t0 = time.perf_counter()
    for name in EXPERIMENTS:
        run_experiment(
            name,
            args.seeds,
            out / name,
            jobs=args.jobs,
            quick=args.quick,
            backend=args.backend,
            address=args.address,
            resume=args.resume,
        )
    rep = write(
        out,
        load_summaries(out, list(EXPERIMENTS)),
        time.perf_counter() - t0,
        args.seeds,
        args.quick,
    )
    print(f"report: {rep} ({(time.perf_counter() - t0) / 60:.1f} min)")
    return 0


def _report(args: argparse.Namespace) -> int:
    from tdavq_ros.experiments.paper import EXPERIMENTS
    from tdavq_ros.experiments.report import load_summaries, write

    out = Path(args.dir)
    summaries = load_summaries(out, list(EXPERIMENTS))
    if not summaries:
        raise ValueError(f"{out}: no <experiment>/summary.json to report on")
    seeds = max(s["seeds"] for s in summaries.values())
    wall = sum(s["wall_s"] for s in summaries.values())
    quick = any(s.get("quick") for s in summaries.values())
    print(f"report: {write(out, summaries, wall, seeds, quick)}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from tdavq_ros.experiments.sweep import parse_sets, run_sweep

    out = Path(args.out or f"runs/sweep-{Path(args.task).stem}")
    rep = run_sweep(
        args.task,
        parse_sets(args.set),
        args.seeds,
        out,
        trials=args.trials,
        jobs=args.jobs,
        backend=args.backend,
        address=args.address,
        resume=args.resume,
        quick=args.quick,
    )
    print(f"sweep: table in {rep}")
    return 0


def _setting_flag(p: argparse.ArgumentParser, cls: Any, name: str) -> None:
    """A flag for a setting, from its one declaration: its name, default, help and check."""
    f, spec = schema.specs(cls)[name]
    k = schema.kind(f)

    def parse(text: str) -> Any:
        try:
            v = {"int": int, "float": float}.get(k, str)(text)
            return schema.coerce(spec.cli, k, spec, v)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    p.add_argument(
        spec.cli, type=parse, default=f.default, help=f"{spec.doc} (default: {f.default})"
    )


def _backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="where runs execute: a local process pool (default) or Ray",
    )
    p.add_argument(
        "--address",
        default=None,
        help="ray: a running cluster to join (default: RAY_ADDRESS, else a local Ray on 127.0.0.1)",
    )
    p.add_argument("--jobs", type=int, default=None, help="parallel runs (default: cores)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tdavq",
        description="TD-AVQ: learn robot motion policies with adaptive state-space partitioning.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    t = sub.add_parser("train", help="one training run (headless, full speed)")
    t.add_argument("config", help="task parameter file (config/*.yaml) or a built-in task name")
    t.add_argument(
        "--trials",
        type=int,
        help="trials in the run (default: from the config; with --resume, "
        "the total the run continues to)",
    )
    _setting_flag(t, PlannerSettings, "seed")
    t.add_argument("--out", default=None, help="output folder (default: runs/<task>-s<seed>)")
    t.add_argument(
        "--resume",
        default=None,
        help="checkpoint (.npz) of a run to continue as if uninterrupted (its folder is the "
        "default --out; the trial log there carries on)",
    )
    _setting_flag(t, PlannerSettings, "save_every")
    t.set_defaults(run=_train)

    e = sub.add_parser("experiment", help="one of the paper's experiments over several seeds")
    e.add_argument(
        "name",
        help="fig5, fig6, grid-maze, peg, grid-peg, peers, ablation (peers' options apply), "
        "merging (the merge frontier and the append-test readings on the critical maze)",
    )
    e.add_argument(
        "--tasks",
        default=None,
        help="peers only: comma-separated tasks (default: critical_maze,peg)",
    )
    e.add_argument(
        "--trials",
        default=None,
        help="peers only: trial budgets, e.g. critical_maze=3000,peg=5000 "
        "(default: 5000 and 10000, the paper's)",
    )
    e.add_argument(
        "--dqn-share",
        type=float,
        default=0.1,
        help="peers only: DQN's fraction of the trial budget (default: 0.1)",
    )
    e.add_argument(
        "--learners",
        default=None,
        help='peers only: comma-separated learner names, e.g. "TD-AVQ,DQN" (default: all)',
    )
    e.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="peers only: a numeric learner setting for every learner, e.g. gamma=0.99",
    )
    e.add_argument(
        "--resume",
        action="store_true",
        help="keep runs already finished in --out (same trial count)",
    )
    e.add_argument("--seeds", type=int, default=10, help="number of seeds (default: 10)")
    _backend_args(e)
    e.add_argument("--out", default=None, help="output folder")
    e.add_argument("--quick", action="store_true", help="few trials: a smoke run")
    e.set_defaults(run=_experiment)

    r = sub.add_parser("reproduce", help="run every experiment and write REPORT.md")
    r.add_argument("--seeds", type=int, default=10, help="number of seeds (default: 10)")
    r.add_argument("--resume", action="store_true", help="keep runs already finished in --out")
    _backend_args(r)
    r.add_argument("--out", default=None, help="output folder")
    r.add_argument("--quick", action="store_true", help="few trials: a smoke run")
    r.set_defaults(run=_reproduce)

    rp = sub.add_parser("report", help="rewrite REPORT.md from the summaries already in DIR")
    rp.add_argument("dir", nargs="?", default="runs/reproduce", help="a reproduce --out folder")
    rp.set_defaults(run=_report)

    w = sub.add_parser("sweep", help="a grid of settings x seeds on one task: SWEEP.md")
    w.add_argument("task", help="task parameter file or built-in task name")
    w.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=V1,V2",
        help="a learner or run setting and its values, e.g. rho=0.01,0.2 (repeatable: the grid)",
    )
    w.add_argument("--seeds", type=int, default=2, help="seeds per setting (default: 2)")
    w.add_argument("--trials", type=int, default=None, help="trials per run (default: the task's)")
    w.add_argument("--out", default=None, help="output folder (default: runs/sweep-<task>)")
    w.add_argument("--resume", action="store_true", help="keep runs already finished in --out")
    w.add_argument("--quick", action="store_true", help="30 trials per run: a smoke run")
    _backend_args(w)
    w.set_defaults(run=_sweep)

    a = sub.add_parser("analyze", help="figures and a summary from a recorded rosbag")
    a.add_argument("bag", help="rosbag2 directory")
    a.add_argument("--out", default=None, help="output folder (default: <bag>_analysis)")
    a.add_argument(
        "--pose-topic",
        default=None,
        help="the pose's topic: PoseStamped, Odometry or PoseWithCovarianceStamped "
        "(default: the one the planner used, else pose, odom or amcl_pose)",
    )
    a.add_argument("--cmd-topic", default=None,
                   help="the commands' topic: Twist or TwistStamped (default: the one the "
                   "planner published, else cmd_vel)")  # fmt: skip
    a.set_defaults(run=_analyze)

    mp = sub.add_parser("map", help="save a live or recorded map; look at a map file")
    mp.add_argument("action", choices=("save", "show"),
                    help="save: a nav_msgs/OccupancyGrid (live, or --bag) as map_server files; "
                    "show: a map file's size, walls and lattice, and a picture")  # fmt: skip
    mp.add_argument("path", help="save: the files' stem (PATH.yaml, PATH.pgm); show: a map.yaml")
    mp.add_argument("--topic", default=None, help="the OccupancyGrid topic (default: /map)")
    mp.add_argument("--bag", default=None, help="save: read the map from this bag, not live")
    mp.add_argument("--timeout", type=float, default=10.0, help="save, live: s to wait")
    mp.add_argument("--step", type=float, default=0.5, help="show: the lattice step (m)")
    mp.add_argument("--radius", type=float, default=0.125, help="show: the robot's radius (m)")
    mp.add_argument("--png", default=None, help="show: the picture (default: PATH.preview.png)")
    mp.set_defaults(run=_map)

    d = sub.add_parser("demo", help="the main job: sim + planner as ROS processes")
    d.add_argument("--task", default="open_maze", help="task name (default: open_maze)")
    d.add_argument(
        "--trials",
        type=int,
        default=None,
        help="number of trials (default: 600 open maze, 2000 critical maze, 1500 peg)",
    )
    d.add_argument("--out", default=None, help="output folder (default: runs/demo-<task>-...)")
    d.add_argument("--no-record", action="store_true", help="do not record a bag")
    _setting_flag(d, PlannerSettings, "executor")
    d.set_defaults(run=_demo)
    return p


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # SIGTERM (a job scheduler, `kill`) stops as Ctrl-C does: runs in flight are stopped, the
    # finished ones stay on disk for --resume (without this the workers outlived the command)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as e:  # bad input: say what, not a traceback
        print(f"tdavq {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"tdavq {args.command}: interrupted (metrics and checkpoint so far are kept)",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
