"""``tdavq experiment merging``: where merging matters on the critical maze (issue 13).

Four sweeps of ``tdavq sweep`` on the critical-region maze, each over ``--seeds`` seeds at the
task's full budget, into ``<out>/<study>/``:

- ``reference``: the task file's defaults without merging (merge_every = 0);
- ``frontier``: rho x merge_every, the merge frontier (cells against learning and path length);
- ``readings-chi``: what the append test compares with chi (``chi_signal``: the discounted
  accumulated reward, the TD error), without and with merging;
- ``readings-cost``: a small per-step cost (``step_reward``), without and with merging: with it
  every long stay in a cell makes |accReward| grow, so the partition refines away from walls.

``MERGING.md`` has one table per part and the figures; its verdicts are computed from the rows.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.core import load
from tdavq_ros.experiments.runs import learner_reach
from tdavq_ros.experiments.sweep import label, median_range, run_sweep, sweep_config

TASK = "critical_maze"
STUDIES: dict[str, dict[str, list[Any]]] = {
    "reference": {"merge_every": [0]},
    "frontier": {"rho": [0.0, 0.01, 0.05, 0.1, 0.2, 0.5], "merge_every": [100, 500]},
    "readings-chi": {"chi_signal": ["discounted", "td_error"], "merge_every": [0, 500]},
    "readings-cost": {"step_reward": [-0.1], "merge_every": [0, 500]},
}
STRETCH_TARGET = 1.25  # greedy path / shortest path that counts as a good path (the issue's)
PAPER = {"no_merge": 204, "merge": 90, "on_path": 15}


def run_merging(
    seeds: int,
    out: str | os.PathLike[str],
    jobs: int | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    quick: bool = False,
    studies: list[str] | None = None,
) -> Path:
    """Every study's sweep (``--resume`` keeps finished runs), then MERGING.md."""
    out = Path(out)
    for name in studies or list(STUDIES):
        if name not in STUDIES:
            raise ValueError(f"unknown study {name!r} (known: {', '.join(STUDIES)})")
        run_sweep(TASK, STUDIES[name], seeds, out / name, jobs=jobs, backend=backend,
                  address=address, resume=resume, quick=quick)  # fmt: skip
    return write_merging(out)


def _load(out: Path, study: str) -> dict[str, list[dict[str, Any]]]:
    """A study's runs by setting label (runs that failed left out); a run summarized before
    ``learner_reach`` existed gets it from its checkpoint."""
    f = out / study / "sweep.json"
    if not f.exists():
        return {}
    groups: dict[str, list[dict[str, Any]]] = {}
    rows, added = json.loads(f.read_text()), False
    for r in rows:
        if "error" in r:
            continue
        ckpt = out / study / (r["label"] or "defaults") / f"seed{r['seed']}" / "checkpoint.npz"
        if "learner_reach" not in r and ckpt.exists():
            r["learner_reach"] = _learner_reach(ckpt, r["setting"])
            added = True
        groups.setdefault(r["label"] or "defaults", []).append(r)
    if added:  # kept, so the table can be rewritten where the checkpoints are not (docs/)
        f.write_text(json.dumps(rows, indent=1))
    return groups


def _learner_reach(ckpt: Path, setting: dict[str, Any]) -> float:
    """Share of the start line from which the saved learner, acting at epsilon 0, arrives."""
    cfg = sweep_config(TASK, setting, None)
    world = cfg.make_world()
    try:
        return learner_reach(cfg, load(ckpt), world)
    finally:
        world.close()


def _vals(rs: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rs if key in r and not math.isnan(float(r[key]))]


def _med(rs: list[dict[str, Any]], key: str) -> float:
    v = _vals(rs, key)
    return float(np.median(v)) if v else float("nan")


def _cell(rs: list[dict[str, Any]], key: str, fmt: str) -> str:
    return median_range(_vals(rs, key), fmt)


def _solved(rs: list[dict[str, Any]]) -> int:
    return sum(bool(r["solved"]) for r in rs)


HEADER = [
    "| setting | seeds | solved | last-100 success | cells | peak cells | learner arrives "
    "| greedy arrives | greedy path / shortest | cells on the greedy path | final steps |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
]


def _row(name: str, rs: list[dict[str, Any]]) -> str:
    return (
        f"| {name} | {len(rs)} | {_solved(rs)}/{len(rs)} | {_cell(rs, 'success_last100', '{:.2f}')}"
        f" | {_cell(rs, 'cells', '{:.0f}')} | {_cell(rs, 'max_cells', '{:.0f}')} | "
        f"{_cell(rs, 'learner_reach', '{:.0%}')} | {_cell(rs, 'greedy_reach', '{:.0%}')} | "
        f"{_cell(rs, 'greedy_stretch', '{:.2f}')} | {_cell(rs, 'cells_on_path', '{:.0f}')} | "
        f"{_cell(rs, 'final_steps', '{:.0f}')} |"
    )


def frontier_verdict(ref: list[dict[str, Any]], groups: dict[str, list[dict]]) -> list[str]:
    """Per merge schedule, the setting with the fewest cells that learns as well as no merging:
    seeds solved at most one below it, no seed's last-100 success more than 0.1 below the worst
    seed without merging, median greedy path within STRETCH_TARGET."""
    if not ref or not groups:
        return []
    out = []
    need = _solved(ref) - 1
    floor = min(_vals(ref, "success_last100")) - 0.1
    ref_cells = _med(ref, "cells")
    for every in sorted({r["setting"]["merge_every"] for rs in groups.values() for r in rs}):
        sub = {k: rs for k, rs in groups.items() if rs[0]["setting"]["merge_every"] == every}
        good = {
            k: rs
            for k, rs in sub.items()
            if _solved(rs) >= need
            and min(_vals(rs, "success_last100")) >= floor - 1e-9  # 0.8 - 0.1 < 0.7 in floats
            and _med(rs, "greedy_stretch") <= STRETCH_TARGET
        }
        if not good:
            out.append(f"Merging every {every} trials: no ρ learns as well as no merging.")
            continue
        best = min(good, key=lambda k: (_med(good[k], "cells"), k))
        c = _med(good[best], "cells")
        lost = [k for k in sub if k not in good]
        out.append(
            f"Merging every {every} trials: the fewest cells while learning as well as no "
            f"merging ({_solved(ref)}/{len(ref)} solved, worst seed {floor + 0.1:.0%}, path "
            f"within {STRETCH_TARGET}) is "
            f"{best}: {c:.0f} cells against {ref_cells:.0f} without merging "
            f"({100 * (1 - c / ref_cells):.0f} % fewer), {_solved(good[best])}/"
            f"{len(good[best])} solved."
            + (f" Settings that learn worse: {'; '.join(lost)}." if lost else "")
        )
    return out


def readings_verdict(ref: list[dict[str, Any]], studies: dict[str, dict[str, list]]) -> list[str]:
    """Which reading, if any, gives the paper's shape: about 200 cells without merging (>= 150
    here), under 100 with it, and learning equal (solved within one seed of each other and of
    the reference)."""
    out = []
    pairs: dict[str, dict[int, list[dict]]] = {}
    for groups in studies.values():
        for rs in groups.values():
            st = dict(rs[0]["setting"])
            every = st.pop("merge_every")
            pairs.setdefault(label(st), {})[every] = rs
    for name, by in sorted(pairs.items()):
        no, yes = by.get(0), next((v for k, v in sorted(by.items()) if k > 0), None)
        if not no or not yes:
            continue
        cn, cy = _med(no, "cells"), _med(yes, "cells")
        shape = cn >= 150 and cy < 100
        equal = abs(_solved(no) - _solved(yes)) <= 1 and min(_solved(no), _solved(yes)) >= (
            _solved(ref) - 1 if ref else 0
        )
        what = (
            "the paper's shape"
            if shape and equal
            else "the paper's cell counts but not its equal learning"
            if shape
            else "not the paper's shape"
        )
        out.append(
            f"{name}: {cn:.0f} cells without merging, {cy:.0f} with; solved {_solved(no)}/"
            f"{len(no)} and {_solved(yes)}/{len(yes)} — {what}."
        )
    return out


def write_merging(out: Path) -> Path:
    """MERGING.md from the studies found under ``out``."""
    ref = _load(out, "reference").get("merge_every=0", [])
    front = _load(out, "frontier")
    readings = {s: _load(out, s) for s in ("readings-chi", "readings-cost")}
    budgets = sorted({r["trials"] for g in (front, *readings.values()) for rs in g.values()
                      for r in rs} | {r["trials"] for r in ref})  # fmt: skip
    lines = [
        "# Merging on the critical-region maze",
        "",
        f"Every row: seeds of {'/'.join(map(str, budgets)) or '?'} trials; medians (min–max) "
        "over seeds. Solved: "
        "≥ 90 % success over a seed's last 100 trials. Arrives: the share of the start line "
        "from which the final policy reaches the goal, acting as the learner does at ε = 0 "
        "(bump rule in force) or as a frozen greedy policy (argmax every step, a bump changes "
        "nothing). Greedy path: the frozen greedy policy "
        "from every start of the start line, its length over the shortest path (median over "
        f"starts that reach the goal). Paper: {PAPER['no_merge']} cells without merging, just "
        f"over {PAPER['merge']} with it, about {PAPER['on_path']} cells on the greedy path.",
        "",
        "## Merge frontier",
        "",
        *HEADER,
    ]
    if ref:
        lines.append(_row("no merging (reference)", ref))
    lines += [_row(k, rs) for k, rs in front.items()]
    lines += ["", *[f"- {v}" for v in frontier_verdict(ref, front)], ""]
    if front:
        rows = [
            (f"merge every {rs[0]['setting']['merge_every']}", f"ρ={rs[0]['setting']['rho']:g}",
             _vals(rs, "cells"), _solved(rs))
            for rs in front.values()
        ]  # fmt: skip
        plots.frontier(rows, out / "frontier.png", "Merge frontier on the critical maze",
                       f"seeds solved (of {len(next(iter(front.values())))})",
                       (_vals(ref, "cells"), _solved(ref)) if ref else None)  # fmt: skip
        lines += ["![merge frontier](frontier.png)", ""]
    lines += ["## Finer partitions: other readings of the append test", "", *HEADER]
    if ref:
        lines.append(_row("accReward (Fig. 3), no merging (reference)", ref))
    for groups in readings.values():
        lines += [_row(k, rs) for k, rs in groups.items()]
    lines += ["", *[f"- {v}" for v in readings_verdict(ref, readings)], ""]
    pts = {k: (_vals(rs, "cells"), _vals(rs, "success_last100"))
           for groups in readings.values() for k, rs in groups.items()}  # fmt: skip
    if pts:
        plots.spread(pts, out / "readings.png", "Readings of the append test",
                     "cells at the end", "success over the last 100 trials")  # fmt: skip
        lines += ["![readings](readings.png)", ""]
    path = out / "MERGING.md"
    path.write_text("\n".join(lines) + "\n")
    return path
