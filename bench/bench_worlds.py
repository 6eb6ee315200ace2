"""Steps per second of each world (one core), with a bare PyBullet step for reference.

    python bench/bench_worlds.py [--steps N]

Random actions for the mazes (motion checks and range rings are memoised per lattice point, so
the first visit of a point costs ray casts and later ones are lookups); for the peg two streams:
uniform random actions (mostly free space) and a contact-rich one (down-biased, so most steps
touch the surface or the hole).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from sim_bridge.params import WorldParams
from sim_bridge.worlds import make_world

CONFIG = Path(__file__).resolve().parents[1] / "config"


def rate(world, actions, repeats: int = 3) -> float:
    """Median steps per second over a few repeats of the same action stream."""
    rates = []
    for _ in range(repeats):
        world.reset(seed=0)
        step = world.step
        t0 = time.perf_counter()
        for a in actions:
            step(a)
        rates.append(len(actions) / (time.perf_counter() - t0))
    return statistics.median(rates)


def bare_step_rate(n: int) -> float:
    """A bare PyBullet step of a small scene (box resting on a box) plus a contact query."""
    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -10, physicsClientId=cid)
    ground = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[5, 5, 0.5], physicsClientId=cid)
    pb.createMultiBody(0, ground, -1, [0, 0, -0.5], physicsClientId=cid)
    box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.5, 0.5, 0.5], physicsClientId=cid)
    b = pb.createMultiBody(1, box, -1, [0, 0, 0.5], physicsClientId=cid)
    t0 = time.perf_counter()
    for _ in range(n):
        pb.stepSimulation(physicsClientId=cid)
        pb.getContactPoints(bodyA=b, physicsClientId=cid)
    r = n / (time.perf_counter() - t0)
    pb.disconnect(physicsClientId=cid)
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30000)
    n = ap.parse_args().steps
    rng = np.random.default_rng(0)
    print(f"{'world':<28} {'steps/s':>10}")
    print(f"{'bare pybullet step+contacts':<28} {bare_step_rate(n):>10.0f}")
    for name, n_act in (("open_maze", 4), ("critical_maze", 4), ("peg_in_hole", 8)):
        p = WorldParams.from_file(CONFIG / f"{name}.yaml")
        w = make_world(
            WorldParams.from_dict(
                {
                    **p.to_dict(),
                    "max_steps": 10**9,
                }
            )
        )
        acts = rng.integers(0, n_act, n).tolist()
        print(f"{name + ' (random)':<28} {rate(w, acts):>10.0f}")
        if name == "peg_in_hole":
            down = rng.choice([5, 6, 7, 0, 4], size=n, p=[0.3, 0.3, 0.3, 0.05, 0.05]).tolist()
            w.reset(seed=0)
            touching = 0
            for a in down[:2000]:
                touching += w.step(a)[4]["contact"]
            r = rate(w, down)
            print(
                f"{'peg_in_hole (contact-rich)':<28} {r:>10.0f}   "
                f"({touching / 20:.0f}% of steps in contact)"
            )
        w.close()
    print("target: peg_in_hole above 25000 steps/s")


if __name__ == "__main__":
    main()
