"""Cost of one TD-AVQ learner step: median and p99 for 10-2000 codewords, 2-D/5-D, 4/8 actions.

The learner is given a fixed codebook (appends disabled via a huge chi) and driven by a random
walk whose step is a fraction of the typical cell size, so that, as in the mazes, most steps stay
inside the current cell and some cross into another (a TD update). Each step is timed alone with
perf_counter_ns; the figures are per step and include input validation. The "500 grown" rows
build the codebook by appends, as a run does (storage with spare capacity), not whole.

    python bench/bench_core.py [--steps N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tdavq_ros.core import TDAVQ, LearnerConfig
from tdavq_ros.core.quantizer import Codebook


def bench(
    m: int, dim: int, n_actions: int, steps: int, seed: int = 0, grown: bool = False
) -> dict[str, float]:
    """``grown``: the codebook built by appends, as a run grows it (its storage has spare
    capacity), instead of whole by ``from_arrays``."""
    rng = np.random.default_rng(seed)
    cw = rng.uniform(0.0, 1.0, (m, dim))
    cell = m ** (-1.0 / dim)  # typical codeword spacing in the unit box
    cfg = LearnerConfig(
        dim=dim,
        n_actions=n_actions,
        chi=1e12,
        delta=0.0,
        epsilon_start=0.1,
        epsilon_end=0.1,
        epsilon_schedule="constant",
    )
    a = TDAVQ.from_arrays(cfg, cw, rng.normal(size=(m, n_actions)), seed=seed)
    if grown:
        cb = Codebook(dim)  # from 64 rows, doubling as it fills
        for c in a.codebook.codewords:
            cb.append(c)
        a.codebook = cb
    xs = np.clip(np.cumsum(rng.normal(0, 0.15 * cell, (steps, dim)), axis=0) + 0.5, 0, 1)
    gs = rng.normal(size=steps).tolist()
    bumps = (rng.random(steps) < 0.02).tolist()
    a.start_trial(xs[0])
    t_ns = np.empty(steps, dtype=np.int64)
    td0 = a.td_updates
    clock = time.perf_counter_ns
    step = a.step
    for i in range(steps):
        x = xs[i]
        t0 = clock()
        step(gs[i], x, False, bumps[i])
        t_ns[i] = clock() - t0
    us = t_ns[steps // 10 :] / 1e3  # drop warm-up
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "td_frac": (a.td_updates - td0) / steps,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    print(
        f"{'codewords':>9} {'dim':>3} {'actions':>7} {'median µs':>10} {'p99 µs':>8} "
        f"{'TD steps':>8}"
    )
    for m in (10, 100, 500, 2000):
        for dim in (2, 5):
            for n_actions in (4, 8):
                r = bench(m, dim, n_actions, args.steps)
                print(
                    f"{m:>9} {dim:>3} {n_actions:>7} {r['median_us']:>10.2f} "
                    f"{r['p99_us']:>8.2f} {r['td_frac']:>8.1%}"
                )
    for dim, n_actions in ((2, 4), (5, 8)):
        r = bench(500, dim, n_actions, args.steps, grown=True)
        print(
            f"{'500 grown':>9} {dim:>3} {n_actions:>7} {r['median_us']:>10.2f} "
            f"{r['p99_us']:>8.2f} {r['td_frac']:>8.1%}"
        )
    print("target: median <= 5 µs per step at 500 codewords")


if __name__ == "__main__":
    main()
