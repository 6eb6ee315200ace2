"""Cost of one autosave (snapshot on the control path + atomic write with fsync) at 100 and
1000 cells, foreground and background. Prints medians and p99 in milliseconds.

    .venv/bin/python bench/bench_autosave.py [--repeats 50] [--dir /tmp]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from tdavq_ros.core import TDAVQ, LearnerConfig
from tdavq_ros.core.checkpoint import snapshot, write
from tdavq_ros.training.autosave import Autosaver


def learner(cells: int, dim: int, actions: int) -> TDAVQ:
    cfg = LearnerConfig(dim=dim, n_actions=actions)
    rng = np.random.default_rng(0)
    return TDAVQ.from_arrays(
        cfg, rng.uniform(0, 50, (cells, dim)), rng.normal(size=(cells, actions))
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--dir", default=None, help="folder to write in (default: a temp folder)")
    args = ap.parse_args()
    folder = Path(args.dir or tempfile.mkdtemp(prefix="tdavq-bench-"))
    print(f"autosave cost, {args.repeats} repeats, writing in {folder} (ms: median / p99)")
    print(
        "| cells | dim x actions | snapshot (control path) | write + fsync "
        "| background: control path |"
    )
    print("|---|---|---|---|---|")
    for cells, dim, actions in ((100, 2, 4), (1000, 2, 4), (100, 5, 8), (1000, 5, 8)):
        a = learner(cells, dim, actions)
        snap, wr, bg = [], [], []
        path = folder / f"ck{cells}_{dim}.npz"
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            arrays = snapshot(a, {"world_rng": None})
            t1 = time.perf_counter()
            write(arrays, path)
            t2 = time.perf_counter()
            snap.append(t1 - t0)
            wr.append(t2 - t1)
        saver = Autosaver(path, background=True)
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            saver.save(a, {"world_rng": None})
            bg.append(time.perf_counter() - t0)
            saver.flush()
        saver.close()

        def f(v: list[float]) -> str:
            ms = np.asarray(v) * 1e3
            return f"{np.median(ms):.3f} / {np.percentile(ms, 99):.3f}"

        print(f"| {cells} | {dim} x {actions} | {f(snap)} | {f(wr)} | {f(bg)} |")


if __name__ == "__main__":
    main()
