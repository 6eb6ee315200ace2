"""The Python of one lock-step step without ROS: the planner's online session and the sim's
world, called back to back as the two nodes call them, with no message, no executor, no DDS.

    .venv/bin/python bench/bench_session.py [--task open_maze] [--steps 30000] [--repeat 3]

Prints us per step (median over repeats): the session's ``on_input`` with a lock-step pose
(gate, move, trainer, learner), the reset between trials answered at once, and the sim's
``world.step`` for the command. This is the floor of what the nodes add to a bare ping-pong
per round trip (docs/performance.md, "What bounds lock-step"); inside the nodes the same calls
take longer (caches and the DDS threads share the cores).
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from sim_bridge.params import WorldParams
from sim_bridge.worlds import make_world
from tdavq_ros.training import run_config
from tdavq_ros.training.online import OnlineSession
from tdavq_ros.training.settings import PlannerSettings


class _Answered:
    """A reset service's future that has already answered (success)."""

    def done(self) -> bool:
        return True

    def cancelled(self) -> bool:
        return False

    def result(self) -> Any:
        return type("R", (), {"success": True, "message": "ok"})()

    def add_done_callback(self, cb: Any) -> None:
        cb(self)


def run(task: str, steps: int, out: Path) -> float:
    cfg = run_config.load(task)
    s = PlannerSettings(save_path=str(out / "ck.npz"), control_rate=10.0, save_every=0)
    futures: list[_Answered] = []

    def call_reset() -> _Answered:
        futures.append(_Answered())
        return futures[-1]

    sess = OnlineSession(cfg, s, lockstep=True, call_reset=call_reset, cancel_reset=lambda f: None)
    world = make_world(WorldParams.from_file(cfg.path))
    obs, _ = world.reset(seed=0)
    dirs = [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)]
    sess.activate()
    t = 1.0

    def go(n: int) -> None:
        nonlocal obs, t
        for _ in range(n):
            t += 0.1
            v = sess.on_input("pose", "map", np.array([*obs["pose"], 1.0, 0.0]), t, t)
            while futures:
                f = futures.pop()
                obs, _ = world.reset()
                ans = sess.reset_answered(f)
                if ans:
                    v = ans[0]
            if v is None:
                continue
            vx, vy = v[0], v[1]
            if math.hypot(vx, vy) > 1e-9:
                a = max(range(4), key=lambda a: vx * dirs[a][0] + vy * dirs[a][1])
                obs, *_ = world.step(a)

    go(2000)  # warm: the first trials, the first codewords
    t0 = time.perf_counter()
    go(steps)
    dt = time.perf_counter() - t0
    sess.deactivate()
    sess.finish()
    world.close()
    return dt / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="open_maze")
    ap.add_argument("--steps", type=int, default=30000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    got = []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as d:
            got.append(run(args.task, args.steps, Path(d)))
    print(f"{args.task}: session + world per lock-step step, no ROS: "
          f"{statistics.median(got):.1f} us (median of {args.repeat}: "
          f"{', '.join(f'{x:.1f}' for x in got)})")  # fmt: skip


if __name__ == "__main__":
    main()
