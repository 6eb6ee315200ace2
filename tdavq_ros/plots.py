"""Figures (matplotlib, Agg): partitions, cell counts, learning curves, success rates.

The partition figures take the world object only for its geometry (``walls``, ``goal``,
``width``/``height`` for a maze; ``hole``/``W``/``H`` for the peg), by duck typing: nothing here
imports the simulator.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

ACTION_COLOURS = [
    "#8dd3c7",
    "#fdb462",
    "#bebada",
    "#fb8072",
    "#80b1d3",
    "#b3de69",
    "#fccde5",
    "#d9d9d9",
]


def moving_average(x: Iterable[float], n: int) -> np.ndarray:
    """Mean of the last n values at each position (fewer at the start)."""
    x = np.asarray(list(x), dtype=float)
    if len(x) == 0:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    out = np.empty(len(x))
    for i in range(len(x)):
        lo = max(0, i + 1 - n)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def _save(fig: Any, path: str | os.PathLike[str]) -> None:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def partition(
    agent: Any,
    world: Any,
    path: str | os.PathLike[str],
    title: str,
    directions: Sequence[tuple[float, float]],
    unit: float,
    paths: Sequence[Sequence[tuple[float, float]]] = (),
    res: float = 0.1,
    marks: Sequence[tuple[float, float]] = (),
) -> None:
    """Voronoi cells (coloured by greedy action) with arrows, walls and sampled paths;
    ``marks`` (world units, e.g. the starts from which the policy fails) drawn as crosses.

    A maze is drawn over (x, y); the peg over its position plane at zero force/torque (the
    paper's Fig. 10 projection): the cells are those of the 5-D codebook on that slice.
    """
    cw = np.asarray(agent.codewords)
    if cw.shape[1] == 5:
        bounds = (0.0, world.W, -world.params.hole_depth, world.H)
    else:
        bounds = (0.0, world.width, 0.0, world.height)
    partition_arrays(
        cw,
        np.asarray(agent.q),
        agent.config.scale,
        directions,
        unit,
        path,
        title,
        paths,
        bounds,
        world,
        res,
        marks=marks,
    )


def partition_arrays(
    cw: np.ndarray,
    q: np.ndarray,
    scale: Sequence[float],
    directions: Sequence[tuple[float, float]],
    unit: float,
    path: str | os.PathLike[str],
    title: str,
    paths: Sequence[Sequence[tuple[float, float]]] = (),
    bounds: tuple[float, float, float, float] | None = None,
    world: Any = None,
    res: float = 0.1,
    occupancy: tuple[np.ndarray, float, float, float] | None = None,
    marks: Sequence[tuple[float, float]] = (),
) -> None:
    """The partition figure from arrays (codewords in SI, Q), e.g. a recorded snapshot.

    ``bounds`` (x0, x1, y0, y1) in world units; without it, the codewords' and paths' extent.
    ``world`` (optional) adds walls, goal or hole; ``occupancy`` (occupied[row, col], x0, y0,
    resolution in metres, as a recorded nav_msgs/OccupancyGrid) draws the walls from a bag.
    """
    greedy = q.argmax(axis=1)
    sc = np.asarray(scale, dtype=float)
    if bounds is None and occupancy is not None:
        occ, ox, oy, ores = occupancy
        bounds = (ox / unit, (ox + occ.shape[1] * ores) / unit, oy / unit)
        bounds += ((oy + occ.shape[0] * ores) / unit,)
        res = max(res, (bounds[1] - bounds[0]) / 400, (bounds[3] - bounds[2]) / 400)
    if bounds is None:
        pts_xy = np.vstack([cw[:, :2]] + [np.asarray(p) for p in paths if len(p)]) / unit
        lo, hi = pts_xy.min(axis=0) - 1.0, pts_xy.max(axis=0) + 1.0
        bounds = (lo[0], hi[0], lo[1], hi[1])
        res = max(res, (hi - lo).max() / 400)
    x0, x1, y0, y1 = bounds
    xs = np.arange(x0 + res / 2, x1, res)
    ys = np.arange(y0 + res / 2, y1, res)
    gx, gy = np.meshgrid(xs, ys)
    cws = cw / sc
    lab = np.empty(gx.size, dtype=int)
    flat = np.stack([gx.ravel() * unit, gy.ravel() * unit], axis=1)
    for i in range(0, len(flat), 20000):  # nearest codeword on the zero-force slice, in chunks
        p = np.zeros((len(flat[i : i + 20000]), cw.shape[1]))
        p[:, :2] = flat[i : i + 20000]
        p /= sc
        d = (p**2).sum(1)[:, None] - 2 * p @ cws.T + (cws**2).sum(1)[None, :]
        lab[i : i + 20000] = d.argmin(axis=1)
    lab = lab.reshape(gx.shape)
    fig, ax = plt.subplots(figsize=(max(5.0, (x1 - x0) / 5), max(3.5, (y1 - y0) / 5)))
    n_act = q.shape[1]
    cmap = ListedColormap(ACTION_COLOURS[:n_act])
    ax.imshow(
        greedy[lab],
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap=cmap,
        vmin=-0.5,
        vmax=n_act - 0.5,
        interpolation="nearest",
        alpha=0.9,
    )
    edges = (np.diff(lab, axis=0, prepend=lab[:1]) != 0) | (
        np.diff(lab, axis=1, prepend=lab[:, :1]) != 0
    )
    ax.imshow(
        np.ma.masked_where(~edges, edges),
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap=ListedColormap(["#333333"]),
        interpolation="nearest",
    )
    peg = cw.shape[1] == 5
    if peg:
        shown = np.linalg.norm(cw[:, 2:] / sc[2:], axis=1) < 0.5
    else:
        shown = np.ones(len(cw), dtype=bool)
    if world is not None and peg:
        hl, hr = world.hole
        d = world.params.hole_depth
        ax.fill([x0, hl, hl, x0], [-d, -d, 0, 0], color="#444455")
        ax.fill([hr, x1, x1, hr], [-d, -d, 0, 0], color="#444455")
    elif world is not None:
        for wx0, wy0, wx1, wy1 in world.walls:
            ax.fill([wx0, wx1, wx1, wx0], [wy0, wy0, wy1, wy1], color="#444455")
        g = world.goal
        ax.add_patch(
            plt.Rectangle((g[0], g[1]), g[2] - g[0], g[3] - g[1], fill=False, ec="green", lw=2)
        )
    if occupancy is not None:
        occ, ox, oy, ores = occupancy
        h, w = occ.shape
        ext = (ox / unit, (ox + w * ores) / unit, oy / unit, (oy + h * ores) / unit)
        ax.imshow(
            np.ma.masked_where(~occ, occ),
            origin="lower",
            extent=ext,
            cmap=ListedColormap(["#444455"]),
            interpolation="nearest",
        )
    c = cw[shown, :2] / unit
    d = np.array([directions[a] for a in greedy[shown]]) if shown.any() else np.zeros((0, 2))
    ax.plot(c[:, 0], c[:, 1], "k.", ms=3)
    if len(c):
        ax.quiver(
            c[:, 0],
            c[:, 1],
            d[:, 0],
            d[:, 1],
            angles="xy",
            scale_units="xy",
            scale=1.0 if not peg else 0.5,
            width=0.004,
            color="k",
        )
    for p in paths:
        p = np.asarray(p) / unit
        if len(p):
            ax.plot(p[:, 0], p[:, 1], "-", color="#d62728", lw=1.6)
            ax.plot(p[0, 0], p[0, 1], "o", color="#d62728", ms=5)
    if len(marks):
        m = np.asarray(marks, dtype=float)
        ax.plot(m[:, 0], m[:, 1], "x", color="#ff00ff", ms=6, mew=1.5, label="policy fails")
        ax.legend(loc="upper right", fontsize=7)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (units)")
    ax.set_ylabel("y (units)")
    ax.set_title(f"{title}: {len(cw)} cells")
    _save(fig, path)


def trajectory(
    xy: np.ndarray,
    path: str | os.PathLike[str],
    title: str,
    occupancy: tuple[np.ndarray, float, float, float] | None = None,
) -> None:
    """Where the robot went (metres, the poses in order, coloured by time), over the map's
    walls when the bag has them."""
    fig, ax = plt.subplots(figsize=(6, 5))
    if occupancy is not None:
        occ, ox, oy, res = occupancy
        ax.imshow(occ, origin="lower", cmap="Greys", vmin=0, vmax=1.5, alpha=0.6,
                  extent=(ox, ox + occ.shape[1] * res, oy, oy + occ.shape[0] * res))  # fmt: skip
    if len(xy):
        ax.plot(xy[:, 0], xy[:, 1], color="0.6", lw=0.4, zorder=1)
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=np.arange(len(xy)), s=2, cmap="viridis", zorder=2)
        fig.colorbar(sc, ax=ax, label="pose number (time)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    _save(fig, path)


def histogram(
    values: np.ndarray,
    path: str | os.PathLike[str],
    title: str,
    xlabel: str,
    marker: float | None = None,
    marker_label: str = "",
) -> None:
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if len(values):
        ax.hist(values, bins=60, color="C0", alpha=0.8)
        for q, ls in ((50, "-"), (99, "--")):
            v = np.percentile(values, q)
            ax.axvline(v, color="k", ls=ls, lw=1, label=f"p{q} = {v:.3g}")
    if marker is not None:
        ax.axvline(marker, color="C3", lw=1.5, label=marker_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("count")
    ax.set_title(title)
    ax.legend(fontsize=8)
    _save(fig, path)


def curves(
    series: dict[str, Sequence[np.ndarray]],
    path: str | os.PathLike[str],
    title: str,
    ylabel: str,
    window: int = 1,
    hline: float | None = None,
    hline_label: str = "",
    logy: bool = False,
) -> None:
    """One line per seed (thin) and the median over seeds (thick), per variant. With more than
    four variants the legend goes beside the axes, where it hides no curve."""
    many = len(series) > 4
    fig, ax = plt.subplots(figsize=(9.5 if many else 7, 3.8))
    for k, (name, runs) in enumerate(series.items()):
        colour = f"C{k}"
        runs = [moving_average(r, window) if window > 1 else np.asarray(r, float) for r in runs]
        for r in runs:
            ax.plot(np.arange(1, len(r) + 1), r, color=colour, lw=0.5, alpha=0.35)
        n = min(len(r) for r in runs) if runs else 0
        if n:
            med = np.median(np.stack([r[:n] for r in runs]), axis=0)
            ax.plot(
                np.arange(1, n + 1),
                med,
                color=colour,
                lw=2,
                label=f"{name} (median of {len(runs)})",
            )
    if hline is not None:
        ax.axhline(hline, color="k", ls="--", lw=1, label=hline_label)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if many:
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)


def costs(
    rows: dict[str, tuple[float, float]],
    path: str | os.PathLike[str],
    title: str,
    budget_us: float | None = None,
    budget_label: str = "",
) -> None:
    """Horizontal bars per learner: decision and learning-step cost (µs, log scale)."""
    names = list(rows)
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(7, 0.5 * len(names) + 1.2))
    for k, (label, off) in enumerate((("decision", -0.2), ("learning step", 0.2))):
        v = [rows[n][k] for n in names]
        ax.barh(y + off, v, height=0.38, color=f"C{k}", label=label)
        for yi, vi in zip(y, v):
            if vi == vi:
                ax.text(vi * 1.05, yi + off, f"{vi:.3g}", va="center", fontsize=7)
    if budget_us is not None:
        ax.axvline(budget_us, color="C3", ls="--", lw=1, label=budget_label)
    ax.set_yticks(y, names)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("µs (median)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3, axis="x")
    _save(fig, path)


def spread(
    points: dict[str, tuple[Sequence[float], Sequence[float]]],
    path: str | os.PathLike[str],
    title: str,
    xlabel: str,
    ylabel: str,
) -> None:
    """One point per named group at its medians, with bars from min to max over its members
    (e.g. one setting of a sweep: cells against success over seeds)."""
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    for k, (name, (xs, ys)) in enumerate(points.items()):
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        mx, my = np.median(xs), np.median(ys)
        ax.errorbar(
            mx,
            my,
            xerr=[[mx - xs.min()], [xs.max() - mx]],
            yerr=[[my - ys.min()], [ys.max() - my]],
            fmt="o",
            color=f"C{k % 10}",
            capsize=3,
            label=name,
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if points:
        ax.legend(fontsize=7, loc="best")
    _save(fig, path)


def frontier(
    rows: Sequence[tuple[str, str, Sequence[float], float]],
    path: str | os.PathLike[str],
    title: str,
    ylabel: str,
    reference: tuple[Sequence[float], float] | None = None,
) -> None:
    """One point per setting: median cells (bar: min-max over seeds) against one number per
    setting (e.g. seeds solved); ``rows`` = (series, point label, cells, y), one marker and
    colour per series (e.g. a merge schedule), the point label written beside it; the
    reference (e.g. no merging) as a black star."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    series = list(dict.fromkeys(r[0] for r in rows))
    marks = "osD^v"
    for k, name in enumerate(series):
        pts = [r for r in rows if r[0] == name]
        for i, (_, lab, cells, y) in enumerate(pts):
            c = np.asarray(cells, float)
            m = float(np.median(c))
            ax.errorbar(m, y, xerr=[[m - c.min()], [c.max() - m]], fmt=marks[k % len(marks)],
                        color=f"C{k}", capsize=3, label=name if i == 0 else None)  # fmt: skip
            ax.annotate(lab, (m, y), textcoords="offset points", xytext=(4, 4 + 6 * k),
                        fontsize=7, color=f"C{k}")  # fmt: skip
    if reference is not None:
        c = np.asarray(reference[0], float)
        m = float(np.median(c))
        ax.errorbar(m, reference[1], xerr=[[m - c.min()], [c.max() - m]], fmt="*", ms=12,
                    color="k", capsize=3, label="no merging")  # fmt: skip
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("cells at the end (median, bar: min–max over seeds)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    _save(fig, path)
