"""PEERS.md: the peers table per task, a verdict computed from the rows, and the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros import plots
from tdavq_ros.experiments.runs import SOLVED

from .peers_lineup import DQN_SHARE, LEARN_TIMED, lineup_for, peer_dir, task_config

EARLY = 100  # "lucky" successes: those in a run's first EARLY trials, while epsilon is near 1
TITLES = {
    "peers": ("# TD-AVQ and its peers", "PEERS.md", "peers"),
    "ablation": (
        "# Why TD-AVQ wins: persistence, partition, exploration and horizon taken apart",
        "ABLATION.md",
        "ablation",
    ),
}


def _happened(rows: list[dict[str, Any]], key: str) -> list[float]:
    """A per-seed number over the seeds that have it (None, NaN or -1: never happened)."""
    return [r[key] for r in rows if r.get(key) is not None and r[key] == r[key] and r[key] != -1]


def _med(rows: list[dict[str, Any]], key: str, fmt: str = "{:.0f}", counted: bool = False) -> str:
    """Median of a per-seed number over the seeds that have it; ``counted`` adds how many
    seeds that is, e.g. ``779 (4/5)``."""
    v = _happened(rows, key)
    if not v:
        return "–"
    text = fmt.format(np.median(v))
    return f"{text} ({len(v)}/{len(rows)})" if counted and len(v) < len(rows) else text


def _paths(rows: list[dict[str, Any]]) -> str:
    """How the seeds' runs were stepped: "compiled", "reference", or both with counts. Rows
    from before the field existed ran on the reference path."""
    kinds = [r.get("path", "reference") for r in rows]
    names = sorted(set(kinds))
    if len(names) == 1:
        return names[0]
    return ", ".join(f"{n} {kinds.count(n)}/{len(kinds)}" for n in names)


def verdict(rows: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Sentences from the measured rows: who solved most seeds, and every place a peer beats
    TD-AVQ (more seeds solved; as many and 90 % reached sooner or fewer steps; or 90 % reached
    sooner somewhere though not held)."""
    if not rows:
        return []

    def n_solved(name: str) -> int:
        return sum(r["solved"] for r in rows[name])

    def median(name: str, key: str) -> float:
        v = _happened(rows[name], key)
        return float(np.median(v)) if v else float("nan")

    best = max(rows, key=n_solved)
    top = [n for n in rows if n_solved(n) == n_solved(best)]
    n = len(rows[best])
    if n_solved(best) == 0:
        out = ["No learner solved a seed."]
    else:
        out = [f"Most seeds solved: {', '.join(top)} ({n_solved(best)}/{n})."]
    td = "TD-AVQ"
    if td not in rows:
        return out
    wins = []
    for name in rows:
        if name == td:
            continue
        a, b = n_solved(name), n_solved(td)
        t_p, t_td = median(name, "trial_90pct"), median(td, "trial_90pct")
        if a > b:
            wins.append(f"{name} solves more seeds ({a} vs {b})")
        elif a < b and t_p < t_td:  # reached 90 % somewhere, sooner, without holding it
            k = sum(r["trial_90pct"] >= 0 for r in rows[name])
            wins.append(
                f"{name} reaches 90 % sooner in {k}/{len(rows[name])} seeds (trial {t_p:.0f} vs "
                f"{t_td:.0f}) but holds it in fewer ({a} solved vs {b})"
            )
        elif a == b > 0:
            if t_p < t_td:
                wins.append(f"{name} reaches 90 % sooner (trial {t_p:.0f} vs {t_td:.0f})")
            s_p = float(np.median([r["final_steps"] for r in rows[name] if r["solved"]]))
            s_td = float(np.median([r["final_steps"] for r in rows[td] if r["solved"]]))
            if s_p < s_td:
                wins.append(f"{name} ends with shorter trials ({s_p:.0f} vs {s_td:.0f} steps)")
    if wins:
        out.append("Where a peer beats TD-AVQ: " + "; ".join(wins) + ".")
    else:
        out.append("No peer beats TD-AVQ on seeds solved, trials to 90 % or final steps here.")
    return out


def write_report(
    out: Path,
    tasks: list[str],
    results: list[dict[str, Any]],
    wall: float,
    seeds: int,
    quick: bool,
    budgets: dict[str, int],
    dqn_share: float = DQN_SHARE,
    overrides: dict[str, float] | None = None,
    lineup: str = "peers",
) -> Path:
    title, fname, stem = TITLES[lineup]
    lines = [
        title,
        "",
        f"{seeds} seeds per learner{' (quick mode)' if quick else ''}; wall time "
        f"{wall / 60:.1f} min for this invocation, "
        f"{sum(r.get('wall_s', 0.0) for r in results) / 60:.0f} core-minutes summed over the "
        f"runs ({sum(bool(r.get('resumed')) for r in results)} of {len(results)} read back "
        "from an earlier invocation with --resume). "
        f"Solved: success ≥ {SOLVED:.0%} over a seed's last 100 trials. Medians over seeds; "
        "costs measured in the same process, after the run (µs, median). Every learner's "
        "exploration decays linearly over 80 % of its trials."
        + (
            " Learner settings changed from the task files for every learner: "
            + ", ".join(f"{k} = {v:g}" for k, v in overrides.items())
            + "."
            if overrides
            else ""
        ),
        "",
        "Decision: one greedy action on states of a rollout. Learning step: the learner's "
        "Python step (choose the next action and update) on the reference path, each step of "
        f"about {LEARN_TIMED} timed on further trials of a copy of the trained learner (rows "
        "run before 2026-12-18: every 25th step of the run itself); for DQN one vector step "
        "of 4 worlds per transition, whose gradient step (one per 4 transitions) mostly falls "
        "outside the median. All-in: the run's wall time per transition, world, task and "
        "every update included, on the path the run took (compiled: the numba kernel of "
        "`tdavq_ros.fast`, the same numbers; reference: Python) — the amortised cost; wall: "
        "the learning run alone (before 2026-12-18 it included the decision rollouts). "
        f"Lucky: successes in a run's first {EARLY} trials (ε still near 1), median over seeds.",
        "",
    ]
    for task in tasks:
        lines += [
            f"## {task}",
            "",
            f"Trial budget {budgets[task]} (at most {task_config(task).max_steps} steps each).",
            "",
            "| learner | trials | solved | last-100 success | lucky | first success "
            "| 90 % at trial | final steps (solved) | memory | decision µs | learning step µs "
            "| all-in µs/step | path | wall s/seed | note |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        series: dict[str, list[np.ndarray]] = {}
        rows: dict[str, list[dict[str, Any]]] = {}
        for peer in lineup_for(lineup, task, dqn_share):
            rs = sorted(
                (r for r in results if r["task"] == task and r["peer"] == peer.name),
                key=lambda r: r["seed"],
            )
            if not rs:
                continue
            if "skipped" in rs[0]:
                lines.append(f"| {peer.name} |{' – |' * 13} skipped: {rs[0]['skipped']} |")
                continue
            d = peer_dir(out, task, peer)
            series[peer.name] = [
                np.load(d / f"seed{r['seed']}" / "success.npy").astype(float) for r in rs
            ]
            for r, ok in zip(rs, series[peer.name]):
                r["all_in_us"] = r["wall_s"] / max(r["total_steps"], 1) * 1e6
                r["lucky"] = int(ok[:EARLY].sum())
            rows[peer.name] = rs
            solved = [r for r in rs if r["solved"]]
            lines.append(
                f"| {peer.name} | {rs[0]['trials']} | {len(solved)}/{len(rs)} | "
                f"{_med(rs, 'success_last100', '{:.0%}')} | {_med(rs, 'lucky')} | "
                f"{_med(rs, 'first_success', counted=True)} | "
                f"{_med(rs, 'trial_90pct', counted=True)} | "
                f"{_med(solved, 'final_steps')} | {_med(rs, 'memory')} "
                f"{rs[0]['memory_kind']} | {_med(rs, 'decide_us', '{:.1f}')} | "
                f"{_med(rs, 'learn_us', '{:.1f}')} | {_med(rs, 'all_in_us', '{:.1f}')} | "
                f"{_paths(rs)} | {_med(rs, 'wall_s')} | {peer.note} |"
            )
        lines += ["", *verdict(rows)]
        fig = out / f"{stem}_{task}.png"
        plots.curves(series, fig, f"{task}: success over 100 trials", "success rate", window=100)
        cost_fig = out / f"{stem}_{task}_costs.png"
        plots.costs(
            {
                n: (
                    float(np.median([r["decide_us"] for r in rs])),
                    float(np.median([r["learn_us"] for r in rs])),
                )
                for n, rs in rows.items()
            },
            cost_fig,
            f"{task}: cost per decision and per learning step",
            budget_us=1000.0,
            budget_label="1 kHz control period",
        )
        lines += ["", f"![{task}]({fig.name})", "", f"![{task} costs]({cost_fig.name})", ""]
    path = out / fname
    path.write_text("\n".join(lines) + "\n")
    return path
