"""Full-length check that the compiled fast path reproduces the reference path exactly: every
experiment of the reproduction (mazes and peg) at its full settings, on both paths, compared
trial by trial and in the final learner (Q, codewords, visits, traces, counters, both random
streams).

    .venv/bin/python bench/fast_equivalence.py [--seeds 0,1] [--only fig5,grid-maze] [--tiles]

``--tiles`` checks the tile-coding learners of the peers comparison and the ablation instead,
each at its full budget (on the reference path a peg run is 10-15 min here). One line per
(variant, seed): identical or where it first differs, and each path's wall time.
Exit status 1 if any run differs. test/test_fast.py checks the same on short runs.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from tdavq_ros import fast
from tdavq_ros.experiments import peers_lineup as pl
from tdavq_ros.experiments.paper import EXPERIMENTS
from tdavq_ros.training.runner import train


def one(cfg, seed: int, use_fast: bool):
    world = cfg.make_world()
    try:
        t = time.perf_counter()
        agent, res = train(cfg, seed=seed, world=world, use_fast=use_fast)
        return res, fast.run_state(agent, world), time.perf_counter() - t
    finally:
        world.close()


def differences(a, b) -> str:
    (ra, sa, _), (rb, sb, _) = a, b
    for x, y in zip(ra, rb):
        if x != y:
            return f"trial {x.trial}: {x} vs {y}"
    if len(ra) != len(rb):
        return f"{len(ra)} vs {len(rb)} trials"
    for k in sa:
        va, vb = sa[k], sb[k]
        same = np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb
        if not same:
            return f"final {k}"
    return ""


def runs(tiles: bool):
    """(name, run configuration) of every run to check: the reproduction's variants, or the
    tile-coding peers (each learner once, at its task's budget)."""
    if not tiles:
        for name, exp in EXPERIMENTS.items():
            for v in exp.variants:
                yield f"{name}/{v.name}", v.config(False)
        return
    for task in pl.TASKS:
        seen = {}
        for p in pl.peers_for(task) + pl.ablation_for(task):
            if p.kind == "tiles" and p.name not in seen:
                seen[p.name] = p
                yield f"{task}/{p.name}", pl.peer_config(task, p, pl.budget(task))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--only", default="", help="comma-separated experiment names")
    ap.add_argument("--tiles", action="store_true", help="the tile-coding peers instead")
    args = ap.parse_args()
    if not fast.available():
        print(f"no fast path: {fast.describe()}")
        return 1
    seeds = [int(s) for s in args.seeds.split(",")]
    bad = 0
    for name, cfg in runs(args.tiles):
        if args.only and name.split("/")[0] not in args.only.split(","):
            continue
        for seed in seeds:
            ref, fst = one(cfg, seed, False), one(cfg, seed, True)
            diff = differences(ref, fst)
            bad += bool(diff)
            steps = sum(r.steps for r in ref[0])
            print(
                f"{name} seed {seed}: {len(ref[0])} trials, {steps} steps, "
                f"{'DIFFERS at ' + diff if diff else 'identical'}; reference "
                f"{ref[2]:.1f} s, fast {fst[2]:.1f} s ({ref[2] / fst[2]:.1f}x)",
                flush=True,
            )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
