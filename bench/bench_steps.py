"""Per-step cost of each reproduction experiment, headless: us per step over a short run.

    .venv/bin/python bench/bench_steps.py [--repeat 3]

Prints one line per experiment (its first variant, seed 0, a fixed number of trials at the
experiment's own settings) with the median over repeats. To compare two versions side by
side, run it from each checkout in turn (PYTHONPATH=<checkout>) on the same machine state.
"""

from __future__ import annotations

import argparse
import statistics
import time

from tdavq_ros.experiments.paper import EXPERIMENTS
from tdavq_ros.training.runner import train

TRIALS = {"fig5": 200, "fig6": 300, "grid-maze": 20, "peg": 300, "grid-peg": 60}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="", help="comma-separated experiment names")
    args = ap.parse_args()
    names = [n for n in TRIALS if not args.only or n in args.only.split(",")]
    for name in names:
        cfg = EXPERIMENTS[name].variants[0].config(False)
        per_step = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            _, res = train(cfg, seed=0, trials=TRIALS[name])
            per_step.append((time.perf_counter() - t) / sum(r.steps for r in res) * 1e6)
        print(
            f"{name:10s} {TRIALS[name]:4d} trials  {statistics.median(per_step):6.1f} us/step "
            f"(min {min(per_step):.1f}, max {max(per_step):.1f})",
            flush=True,
        )


if __name__ == "__main__":
    main()
