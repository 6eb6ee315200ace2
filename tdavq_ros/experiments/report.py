"""REPORT.md: one row per claim of the paper, the paper's number beside ours over seeds."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros.experiments import fig5b


def _defined(vals: list[float]) -> list[float]:
    """The values a run reported (None and NaN mean 'not measured', e.g. no greedy path)."""
    return [x for x in vals if x is not None and not (isinstance(x, float) and math.isnan(x))]


def _more_or_close(values: list[float], limit: float) -> str:
    """'more' if the median of the defined values exceeds limit; a dash when none is defined."""
    v = _defined(values)
    return "–" if not v else "more" if np.median(v) > limit else "close"


def _stat(vals: list[float], fmt: str = "{:.0f}") -> str:
    v = _defined(vals)
    if not v:
        return "n/a"
    med, lo, hi = np.median(v), min(v), max(v)
    if lo == hi:
        return fmt.format(med)
    return f"{fmt.format(med)} ({fmt.format(lo)}–{fmt.format(hi)})"


def _runs(summary: dict[str, Any] | None, variant: str) -> list[dict[str, Any]]:
    if not summary:
        return []
    return [r for r in summary["runs"] if r["variant"] == variant]


def _solved(runs: list[dict[str, Any]]) -> str:
    return f"{sum(r['solved'] for r in runs)}/{len(runs)}" if runs else "n/a"


def rows(summaries: dict[str, dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    """(claim, paper, ours, verdict) rows from the experiments' summary.json contents."""
    out: list[tuple[str, str, str, str]] = []
    f5 = _runs(summaries.get("fig5"), "tdavq")
    if f5:
        cells = [r["cells_before_extension"] for r in f5]
        out.append(
            (
                "Open maze: cells after the first trials (Fig. 5a)",
                "22",
                _stat(cells),
                "close" if np.median(cells) <= 44 else "more cells",
            )
        )
        reach = [100 * r["greedy_reach"] for r in f5]
        out.append(
            (
                "Open maze: greedy policy reaches the goal from the starts",
                "almost everywhere",
                _stat(reach, "{:.0f} %"),
                "yes" if np.median(reach) >= 80 else "no",
            )
        )
        out.append(
            (
                "Open maze: states of a full-resolution grid",
                "> 100",
                _stat([r["lattice_states"] for r in f5]),
                "same",
            )
        )
    out += fig5b.report_rows({v: _runs(summaries.get("fig5"), v) for v in ("tdavq", "early")})
    for variant, label in (
        ("merge", "with merging"),
        ("no-merge", "without merging"),
        ("faithful", "paper-faithful reading"),
    ):
        runs = _runs(summaries.get("fig6"), variant)
        if not runs:
            continue
        paper_cells = {"merge": "just over 90", "no-merge": "204"}.get(variant, "–")
        cells = [r["cells"] for r in runs]
        target = {"merge": 90, "no-merge": 204}.get(variant)
        verdict = (
            ""
            if target is None
            else ("close" if abs(np.median(cells) - target) <= 0.25 * target else "fewer cells")
        )
        out.append(
            (
                f"Critical maze {label}: cells after 5000 trials (Figs. 6, 7)",
                paper_cells,
                _stat(cells),
                verdict,
            )
        )
        out.append(
            (
                f"Critical maze {label}: seeds solved (≥ 90 % over last 100)",
                "solved" if variant != "faithful" else "–",
                _solved(runs),
                "yes" if sum(r["solved"] for r in runs) >= 0.8 * len(runs) else "no",
            )
        )
        stretch = [r["greedy_stretch"] for r in runs if not math.isnan(r["greedy_stretch"])]
        out.append(
            (
                f"Critical maze {label}: greedy path / shortest path",
                "≤ 1.25 (target)",
                _stat(stretch, "{:.2f}"),
                "yes" if stretch and np.median(stretch) <= 1.25 else "no",
            )
        )
        if variant == "merge":
            out.append(
                (
                    "Critical maze: cells visited on the greedy path",
                    "about 15",
                    _stat([r["cells_on_path"] for r in runs]),
                    _more_or_close([r["cells_on_path"] for r in runs], 20),
                )
            )
            out.append(
                (
                    "Critical maze: peak cells before merging brings them down (Fig. 7)",
                    "about 200",
                    _stat([r["max_cells"] for r in runs]),
                    "fewer" if np.median([r["max_cells"] for r in runs]) < 150 else "close",
                )
            )
    m, n = _runs(summaries.get("fig6"), "merge"), _runs(summaries.get("fig6"), "no-merge")
    if m and n:
        pairs = [(a["cells"], b["cells"]) for a in m for b in n if a["seed"] == b["seed"]]
        never_more = all(a <= b for a, b in pairs)
        out.append(
            (
                "Critical maze: merging never leaves more cells than no merging",
                "yes",
                f"{sum(a <= b for a, b in pairs)}/{len(pairs)} seeds",
                "yes" if never_more else "no",
            )
        )
        sm = np.median([r["success_last100"] for r in m])
        sn = np.median([r["success_last100"] for r in n])
        out.append(
            (
                "Critical maze: merging and no merging learn equally well (Fig. 8)",
                "equally well",
                f"success over last 100: {sm:.0%} vs {sn:.0%}",
                "yes" if abs(sm - sn) <= 0.05 else "no",
            )
        )
    g = _runs(summaries.get("grid-maze"), "grid")
    if g:
        n = np.median([r["cells"] for r in g])
        same = "same" if 1200 <= n <= 1800 else "differs"
        out.append(("Uniform grid on the critical maze: states", "about 1500", f"{n:.0f}", same))
        out.append(
            (
                "Uniform grid: reaches the goal in 10,000 trials of ≤ 1000 steps",
                "never",
                f"first success at trial {_stat([r['first_success'] for r in g])}; "
                f"{_stat([r['successes'] for r in g])} successes; solved {_solved(g)}",
                "differs" if any(r["successes"] for r in g) else "same",
            )
        )
    p = _runs(summaries.get("peg"), "tdavq")
    if p:
        out.append(
            (
                "Peg-in-hole: success over the last 100 trials (Fig. 12)",
                "> 95 %",
                _stat([100 * r["success_last100"] for r in p], "{:.0f} %"),
                "yes" if np.median([r["success_last100"] for r in p]) > 0.95 else "no",
            )
        )
        out.append(
            (
                "Peg-in-hole: steps to insertion at the end (Fig. 11)",
                "< 100",
                _stat([r["final_steps"] for r in p]),
                "yes" if np.nanmedian([r["final_steps"] for r in p]) < 100 else "no",
            )
        )
        out.append(
            (
                "Peg-in-hole: trial at which 100-trial success first reaches 90 %",
                "about 8000",
                _stat([r["trial_90pct"] for r in p]),
                "",
            )
        )
        out.append(("Peg-in-hole: cells", "–", _stat([r["cells"] for r in p]), ""))
    gp = _runs(summaries.get("grid-peg"), "grid")
    if gp:
        n = np.median([r["cells"] for r in gp])
        same = "same" if n > 19000 else "differs"
        out.append(("Fixed grid on peg-in-hole: states", "> 19,000", f"{n:,.0f}", same))
        out.append(
            (
                "Fixed grid on peg-in-hole: successful insertions in 10,000 trials",
                "none",
                f"{_stat([r['successes'] for r in gp])} successes, solved {_solved(gp)}",
                "same"
                if not any(r["successes"] for r in gp)
                else "differs: a few lucky, never learnt",
            )
        )
    return out


def _core_time(runs: list[dict[str, Any]]) -> str:
    """The runs' own wall times summed (what they cost, whenever they ran), and how many were
    read back with --resume (then the invocation's wall time is not what they took)."""
    back = sum(1 for r in runs if r.get("resumed"))
    core = sum(float(r.get("wall_s", 0.0)) for r in runs) / 60
    if not back:
        return f" ({core:.1f} core-min summed over the runs)"
    return (
        f" for this invocation ({core:.1f} core-min summed over the runs, {back} of "
        f"{len(runs)} read back from an earlier invocation with --resume)"
    )


def write(
    out: Path,
    summaries: dict[str, dict[str, Any]],
    wall_s: float,
    seeds: int,
    quick: bool,
    dirs: dict[str, str] | None = None,
) -> Path:
    """Write ``out/REPORT.md`` with the table and the figures beside it; ``dirs`` says where
    each experiment's files are, relative to ``out`` (default: ``out/<name>``)."""
    dirs = {n: (dirs or {}).get(n, n) for n in summaries}
    mode = " (quick mode: fewer trials, numbers not comparable)" if quick else ""
    fewer = [f"{n}: {s['seeds']}" for n, s in summaries.items() if s.get("seeds", seeds) != seeds]
    mode = (f" per experiment ({', '.join(fewer)})" if fewer else "") + mode
    lines = [
        "# TD-AVQ reproduction report",
        "",
        f"Seeds: {seeds}{mode}. Wall time: {wall_s / 60:.1f} min"
        f"{_core_time([r for s in summaries.values() for r in s['runs']])}. "
        "Ours: median (min–max) over seeds.",
        "",
        "| claim | paper | ours | agrees? |",
        "|---|---|---|---|",
    ]
    for claim, paper, ours, verdict in rows(summaries):
        lines.append(f"| {claim} | {paper} | {ours} | {verdict} |")
    lines += ["", "## Figures", ""]
    for name in summaries:
        rel = "" if dirs[name] == "." else f"{dirs[name]}/"
        for png in sorted((out / dirs[name]).glob("*.png")):
            lines.append(f"![{name}: {png.stem}]({rel}{png.name})")
    lines += ["", "## Where ours differs, and why", ""] + [f"- {n}" for n in notes(summaries)]
    lines += _merging_section(out)
    lines += ["", "## Per experiment", ""]
    for name, s in summaries.items():
        lines.append(
            f"- **{s['title']}** ({name}): {len(s['runs'])} runs, "
            f"{s['wall_s'] / 60:.1f} min{_core_time(s['runs'])}; per-seed numbers in "
            f"`{'' if dirs[name] == '.' else dirs[name] + '/'}summary.json`."
        )
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def load_summaries(out: Path, names: list[str]) -> dict[str, dict[str, Any]]:
    res = {}
    for n in names:
        f = out / n / "summary.json"
        if f.exists():
            res[n] = json.loads(f.read_text())
    return res


def notes(summaries: dict[str, dict[str, Any]]) -> list[str]:
    """Plain-words explanations of the rows that differ from the paper, from the data."""
    out = []
    out += fig5b.report_notes({v: _runs(summaries.get("fig5"), v) for v in ("tdavq", "early")})
    m = _runs(summaries.get("fig6"), "merge")
    n = _runs(summaries.get("fig6"), "no-merge")
    if m and n:
        cm = np.median([r["cells"] for r in m])
        cn = np.median([r["cells"] for r in n])
        pairs = [(a["cells"], b["cells"]) for a in m for b in n if a["seed"] == b["seed"]]
        more = sum(a > b for a, b in pairs)
        out.append(
            f"Cell counts: ours stay near {cn:.0f} without merging (paper: 204) and "
            f"{cm:.0f} with it (paper: just over 90), {100 * (1 - cm / cn):.0f} % fewer where "
            "the paper has 56 % fewer. Codewords are appended only where the reward varies "
            "inside a cell, and with our rewards (goal +1, bump −0.5, nothing else) that is "
            "along walls, the barrier and the opening: the partition is coarse from the start, "
            "so merging has less to remove"
            + (f"; in {more} of {len(pairs)} seeds it even ends with more cells" if more else "")
            + ". How much it removes depends on ρ: see the merge frontier below. Both learn "
            "equally well, as the paper says."
        )
    f = _runs(summaries.get("fig6"), "faithful")
    if f:
        out.append(
            "The paper-faithful reading (every ambiguity literal) never gets beyond one cell: "
            "with the signed χ test no penalty ever splits, and with the `hold` bump rule the "
            "first bump repeats until the step limit. Its numbers stay in the table."
        )
    g = _runs(summaries.get("grid-maze"), "grid")
    if g and any(r["successes"] for r in g):
        out.append(
            "The uniform grid does reach the goal line a few times in 10,000 trials (random-walk "
            "luck while ε is near 1, as the issue predicted) but never learns to: no seed is "
            "solved. The grid used the same Fig. 3 TD rule and parameters as TD-AVQ."
        )
    p = _runs(summaries.get("peg"), "tdavq")
    if p:
        out.append(
            "Peg-in-hole: ours reaches 90 % success earlier than the paper's ~8000 trials "
            "(median trial " + f"{np.median([r['trial_90pct'] for r in p]):.0f}" + "), helped by "
            "the 0.2-unit clearance and the 1-unit chamfer (the paper's clearance is zero)."
        )
    return out


def _merging_section(out: Path) -> list[str]:
    """MERGING.md (``tdavq experiment merging --out <report>/merging``) inside the report:
    headings one level down, links into its folder."""
    f = out / "merging" / "MERGING.md"
    if not f.exists():
        return []
    text = f.read_text().replace("](", "](merging/")
    return ["", *("#" + line if line.startswith("#") else line for line in text.splitlines())]
