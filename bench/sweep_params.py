"""Parameter sweep: a grid of learner settings on one task, a few seeds each, one table.

    python bench/sweep_params.py critical_maze --seeds 2 --trials 5000 \\
        --set delta=1.0,1.5 --set rho=0.01,0.05 [--jobs 2]

Prints, per setting: seeds solved, median success over the last 100 trials, final steps, cells
(and peak cells), wall time. The README's "Parameters" section quotes these tables.
"""

from __future__ import annotations

import argparse
import itertools
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from tdavq_ros.experiments.paper import summarize
from tdavq_ros.training import run_config
from tdavq_ros.training.runner import train

RUN_KEYS = ("merge_every", "max_steps")


def _value(v: str):
    for cast in (int, float):
        try:
            return cast(v)
        except ValueError:
            pass
    return v


def one(task: str, setting: dict, seed: int, trials: int) -> dict:
    cfg = run_config.load(task)
    run = {k: v for k, v in setting.items() if k in RUN_KEYS}
    learner = {k: v for k, v in setting.items() if k not in RUN_KEYS and k != "kind"}
    cfg = cfg.replace(trials=trials, **run).with_learner(**learner)
    if "kind" in setting:
        cfg = cfg.replace(learner_kind=setting["kind"])
    t0 = time.perf_counter()
    agent, res = train(cfg, seed=seed)
    return summarize(cfg, res, agent, time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--trials", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2")
    args = ap.parse_args()
    axes = {}
    for s in args.set:
        k, _, vs = s.partition("=")
        axes[k] = [_value(v) for v in vs.split(",")]
    settings = [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())] or [{}]
    jobs = [(st, seed) for st in settings for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        res = list(
            pool.map(
                one,
                [args.task] * len(jobs),
                [j[0] for j in jobs],
                [j[1] for j in jobs],
                [args.trials] * len(jobs),
            )
        )
    print(f"{args.task}, {args.trials} trials, {args.seeds} seeds per setting")
    print(
        f"{'setting':<40} {'solved':>6} {'succ':>5} {'steps':>6} {'cells':>6} {'peak':>5} "
        f"{'1st':>5} {'s/run':>6}"
    )
    for st in settings:
        rs = [r for (s, _), r in zip(jobs, res) if s == st]
        label = " ".join(f"{k}={v}" for k, v in st.items()) or "(file defaults)"
        print(
            f"{label:<40} {sum(r['solved'] for r in rs):>3}/{len(rs):<2} "
            f"{np.median([r['success_last100'] for r in rs]):>5.2f} "
            f"{np.nanmedian([r['final_steps'] for r in rs]):>6.1f} "
            f"{np.median([r['cells'] for r in rs]):>6.0f} "
            f"{np.median([r['max_cells'] for r in rs]):>5.0f} "
            f"{np.median([r['first_success'] for r in rs]):>5.0f} "
            f"{np.median([r['wall_s'] for r in rs]):>6.1f}"
        )


if __name__ == "__main__":
    main()
