"""Per-step cost of each reproduction experiment, headless: us per step over a short run, on the
reference path and (mazes, numba installed) the compiled fast path side by side.

    .venv/bin/python bench/bench_steps.py [--repeat 3] [--only fig5,grid-maze]

Prints one line per experiment and path (its first variant, seed 0, a fixed number of trials at
the experiment's own settings) with the median over repeats, the two paths alternating within
each repeat; then the fast path's speed-up. The kernel is compiled (or loaded from numba's
cache) by a warm-up run first, outside the timing. To compare two versions of the code, run it
from each checkout in turn (PYTHONPATH=<checkout>) on the same machine state.
"""

from __future__ import annotations

import argparse
import statistics
import time

from tdavq_ros import fast
from tdavq_ros.experiments.paper import EXPERIMENTS
from tdavq_ros.training.runner import train

TRIALS = {"fig5": 200, "fig6": 300, "grid-maze": 20, "peg": 300, "grid-peg": 60}


def per_step(cfg, trials: int, use_fast: bool, world) -> float:
    t = time.perf_counter()
    _, res = train(cfg, seed=0, trials=trials, use_fast=use_fast, world=world)
    return (time.perf_counter() - t) / sum(r.steps for r in res) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="", help="comma-separated experiment names")
    args = ap.parse_args()
    names = [n for n in TRIALS if not args.only or n in args.only.split(",")]
    print(f"fast path: {fast.describe()}")
    for name in names:
        cfg = EXPERIMENTS[name].variants[0].config(False)
        paths = [False]
        worlds = {False: cfg.make_world()}
        if fast.available() and cfg.task.kind == "maze":
            paths.append(True)
            worlds[True] = cfg.make_world()
            t = time.perf_counter()  # compile or load the kernel, explore the world's tables
            train(cfg, seed=0, trials=1, use_fast=True, world=worlds[True])
            print(f"{name:10s} fast path set-up (kernel, tables) {time.perf_counter() - t:.2f} s")
        train(cfg, seed=0, trials=1, use_fast=False, world=worlds[False])  # warm the ray memo
        times: dict[bool, list[float]] = {p: [] for p in paths}
        for _ in range(args.repeat):
            for p in paths:
                times[p].append(per_step(cfg, TRIALS[name], p, worlds[p]))
        for w in worlds.values():
            w.close()
        for p in paths:
            v = times[p]
            print(
                f"{name:10s} {'fast' if p else 'reference':9s} {TRIALS[name]:4d} trials  "
                f"{statistics.median(v):6.2f} us/step (min {min(v):.2f}, max {max(v):.2f})",
                flush=True,
            )
        if len(paths) == 2:
            ratios = [r / f for r, f in zip(times[False], times[True])]
            print(f"{name:10s} speed-up  {statistics.median(ratios):.1f}x (median of paired runs)")


if __name__ == "__main__":
    main()
