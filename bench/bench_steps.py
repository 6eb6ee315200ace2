"""Per-step cost of each reproduction experiment, headless: us per step over a short run, on the
reference path and (numba installed) the compiled fast path side by side.

    .venv/bin/python bench/bench_steps.py [--repeat 3] [--only fig5,grid-maze]

Prints one line per experiment and path (its first variant, seed 0, a fixed number of trials at
the experiment's own settings; ``tiles-maze`` and ``tiles-peg`` are the peers comparison's tile
coding, 5 and 2 grid cells per tile) with the median over repeats, the two paths alternating
within each repeat; then the fast path's speed-up. The kernel is compiled (or loaded from
numba's cache) by a warm-up run first, outside the timing. For the peg, PyBullet's bare step is
timed too (``stepSimulation`` alone, inside the same kind of run: random actions from the peg's
starts), and the fast path's step is given as a multiple of it; the line before says whether its
world step went through PyBullet's C API (``tdavq_ros.fast.bullet``) or its Python calls
(``TDAVQ_BULLET_CAPI=0`` compares the two), and a last line times the world's compiled step
alone (``bullet.push_many``: no task, no learner) as a multiple of the bare step. To compare
two versions of the code, run it from each checkout in turn (PYTHONPATH=<checkout>) on the
same machine state.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pybullet as pb

from tdavq_ros import fast
from tdavq_ros.experiments.paper import EXPERIMENTS
from tdavq_ros.experiments.peers_lineup import peers_for, task_config
from tdavq_ros.training.runner import train

TRIALS = {
    "fig5": 200, "fig6": 300, "grid-maze": 20, "peg": 300, "grid-peg": 60,
    "tiles-maze": 20, "tiles-peg": 60,
}  # fmt: skip
TILES = {"tiles-maze": ("critical_maze", "tiles 5x"), "tiles-peg": ("peg", "tiles 2x")}


def config(name: str):
    """The run configuration of a benchmark row."""
    if name not in TILES:
        return EXPERIMENTS[name].variants[0].config(False)
    task, peer = TILES[name]
    p = next(p for p in peers_for(task) if p.name == peer)
    return task_config(task).replace(learner_kind="tiles", tiles=p.tiles)


def per_step(cfg, trials: int, use_fast: bool, world) -> float:
    t = time.perf_counter()
    _, res = train(cfg, seed=0, trials=trials, use_fast=use_fast, world=world)
    return (time.perf_counter() - t) / sum(r.steps for r in res) * 1e6


def bare_physics_step(world, steps: int = 20000, trial: int = 600) -> float:
    """us per ``pb.stepSimulation`` of the peg world alone, the peg driven by random actions
    and reset every ``trial`` steps (each call timed on its own; the rest is outside)."""
    rng = np.random.default_rng(0)
    world.reset(seed=0)
    cid, total = world._cid, 0.0
    for i in range(steps):
        if i % trial == 0:
            world.reset()
        dx, dy = world._moves[int(rng.integers(8))]
        pb.resetBaseVelocity(world.peg, [dx / world.params.dt, dy / world.params.dt, 0.0],
                             [0.0, 0.0, 0.0], physicsClientId=cid)  # fmt: skip
        t = time.perf_counter()
        pb.stepSimulation(physicsClientId=cid)
        total += time.perf_counter() - t
        world._read()
    return total / steps * 1e6


def compiled_world_step(world, steps: int = 20000, trial: int = 300) -> float:
    """us per step of the peg world alone on the fast path's C-API route (``bullet.push``:
    the velocity, the physics step, the pose and contact queries, the wrench), random actions,
    a reset every ``trial`` steps (outside the timing); nan when the route is refused."""
    from tdavq_ros.fast import bullet

    route = bullet.Route.of(world)
    if isinstance(route, str):
        return float("nan")
    bullet.push_many(*route.args, np.zeros(0, dtype=np.int64))  # compiled or loaded: untimed
    rng = np.random.default_rng(0)
    total, done = 0.0, 0
    while done < steps:
        world.reset(seed=done)
        acts = rng.integers(8, size=trial)
        route.begin()
        t = time.perf_counter()
        code = bullet.push_many(*route.args, acts)
        total += time.perf_counter() - t
        route.end(code)
        done += trial
    return total / done * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="", help="comma-separated experiment names")
    args = ap.parse_args()
    names = [n for n in TRIALS if not args.only or n in args.only.split(",")]
    print(f"fast path: {fast.describe()}")
    for name in names:
        cfg = config(name)
        paths = [False]
        worlds = {False: cfg.make_world()}
        taken = fast.path(worlds[False], cfg.make_task(), cfg.make_agent(0), cfg.max_steps)
        if not isinstance(taken, str):
            paths.append(True)
            worlds[True] = cfg.make_world()
            t = time.perf_counter()  # compile or load the kernel, explore the world's tables
            train(cfg, seed=0, trials=1, use_fast=True, world=worlds[True])
            print(f"{name:10s} fast path set-up (kernel, tables) {time.perf_counter() - t:.2f} s")
            if hasattr(taken, "route"):  # the peg: its step through the C API, or why not
                how = taken.route if isinstance(taken.route, str) else "PyBullet's C API"
                print(f"{name:10s} the world's step on the fast path: {how}")
        train(cfg, seed=0, trials=1, use_fast=False, world=worlds[False])  # warm the ray memo
        times: dict[bool, list[float]] = {p: [] for p in paths}
        bare: list[float] = []
        alone: list[float] = []
        for _ in range(args.repeat):
            for p in paths:
                times[p].append(per_step(cfg, TRIALS[name], p, worlds[p]))
            if cfg.task.kind == "peg":
                bare.append(bare_physics_step(worlds[False]))
                if True in worlds:
                    alone.append(compiled_world_step(worlds[True]))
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
        if bare:
            b = statistics.median(bare)
            print(f"{name:10s} PyBullet's bare step {b:.2f} us; the fast path's step is "
                  f"{statistics.median(times[paths[-1]]) / b:.2f}x it")  # fmt: skip
        if alone:
            a = statistics.median(alone)
            print(f"{name:10s} the world's compiled step alone (no learner, no task) {a:.2f} us, "
                  f"{a / statistics.median(bare):.2f}x the bare step")  # fmt: skip


if __name__ == "__main__":
    main()
