"""Tiny numpy rasterizer for the worlds' top-down pictures (no display, no OpenGL needed).

It takes a world by duck typing (its geometry attributes), so it imports no world module.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

WALL = (60, 60, 70)
FREE = (245, 245, 240)
GOAL = (120, 200, 120)
START = (170, 200, 240)
ROBOT = (210, 40, 40)
BEAM = (240, 190, 40)
PEG = (70, 110, 200)
FORCE = (220, 30, 160)


class Canvas:
    """An RGB image over a world box [x0, x1] x [y0, y1] (y up), ``ppu`` pixels per unit."""

    def __init__(self, x0: float, y0: float, x1: float, y1: float, ppu: float) -> None:
        self.x0, self.y0, self.ppu = x0, y0, ppu
        self.w = math.ceil((x1 - x0) * ppu)
        self.h = math.ceil((y1 - y0) * ppu)
        self.img = np.empty((self.h, self.w, 3), dtype=np.uint8)
        self.img[:] = FREE

    def px(self, x: float, y: float) -> tuple[float, float]:
        return (x - self.x0) * self.ppu, self.h - (y - self.y0) * self.ppu

    def rect(self, x0: float, y0: float, x1: float, y1: float, color) -> None:
        c0, r1 = self.px(x0, y0)
        c1, r0 = self.px(x1, y1)
        r0, r1 = max(round(r0), 0), min(round(r1), self.h)
        c0, c1 = max(round(c0), 0), min(round(c1), self.w)
        if r1 > r0 and c1 > c0:
            self.img[r0:r1, c0:c1] = color

    def polygon(self, pts: list[tuple[float, float]], color) -> None:
        """Fill a convex polygon (world coordinates)."""
        P = np.array([self.px(x, y) for x, y in pts])
        cmin, rmin = np.floor(P.min(axis=0)).astype(int)
        cmax, rmax = np.ceil(P.max(axis=0)).astype(int)
        cmin, rmin = max(cmin, 0), max(rmin, 0)
        cmax, rmax = min(cmax, self.w), min(rmax, self.h)
        if cmax <= cmin or rmax <= rmin:
            return
        cc, rr = np.meshgrid(np.arange(cmin, cmax) + 0.5, np.arange(rmin, rmax) + 0.5)
        inside = np.ones(cc.shape, dtype=bool)
        sign = 0.0
        n = len(P)
        for i in range(n):
            (ax, ay), (bx, by) = P[i], P[(i + 1) % n]
            cross = (bx - ax) * (rr - ay) - (by - ay) * (cc - ax)
            if sign == 0.0:
                sign = 1.0 if np.mean(cross) >= 0 else -1.0
            inside &= cross * sign >= 0
        self.img[rmin:rmax, cmin:cmax][inside] = color

    def disk(self, x: float, y: float, r: float, color) -> None:
        cx, cy = self.px(x, y)
        rp = max(r * self.ppu, 1.5)
        r0, r1 = max(int(cy - rp), 0), min(int(cy + rp) + 1, self.h)
        c0, c1 = max(int(cx - rp), 0), min(int(cx + rp) + 1, self.w)
        if r1 <= r0 or c1 <= c0:
            return
        rr, cc = np.mgrid[r0:r1, c0:c1]
        m = (rr + 0.5 - cy) ** 2 + (cc + 0.5 - cx) ** 2 <= rp * rp
        self.img[r0:r1, c0:c1][m] = color

    def line(self, xa: float, ya: float, xb: float, yb: float, color, width: int = 1) -> None:
        (ca, ra), (cb, rb) = self.px(xa, ya), self.px(xb, yb)
        n = int(max(abs(cb - ca), abs(rb - ra))) + 2
        cs = np.linspace(ca, cb, n)
        rs = np.linspace(ra, rb, n)
        for d in range(-(width // 2), width // 2 + 1):
            r = np.clip(np.round(rs + d).astype(int), 0, self.h - 1)
            c = np.clip(np.round(cs).astype(int), 0, self.w - 1)
            self.img[r, c] = color


def draw_maze(world: Any, ppu: float = 12.0) -> np.ndarray:
    cv = Canvas(-1.0, -1.0, world.width + 1.0, world.height + 1.0, ppu)
    cv.rect(*world.start_region, START)
    cv.rect(*world.goal, GOAL)
    for r in world.walls:
        cv.rect(*r, WALL)
    x, y = world.pos
    for (c, s), d in zip(world.beam_dirs.tolist(), world._ranges.tolist()):
        cv.line(x, y, x + c * d, y + s * d, BEAM)
    cv.disk(x, y, max(world.params.robot_radius, 0.2), ROBOT)
    return cv.img


def draw_peg(world: Any, ppu: float = 8.0) -> np.ndarray:
    p = world.params
    cv = Canvas(-1.0, -p.hole_depth - 2.0, world.W + 1.0, world.H + 1.0, ppu)
    hl, hr = world.hole
    d, c = p.hole_depth, p.hole_chamfer
    cv.polygon([(0.0, -d), (hl, -d), (hl, -c), (hl - c, 0.0), (0.0, 0.0)], WALL)
    cv.polygon([(hr, -d), (world.W, -d), (world.W, 0.0), (hr + c, 0.0), (hr, -c)], WALL)
    cv.rect(hl, -d - 1.0, hr, -d, WALL)
    x, y = world.tip
    w, length = world.peg_w, world.peg_l
    cv.rect(x - w / 2, y, x + w / 2, y + length, PEG)
    fx, fy, _ = world.wrench
    f = math.hypot(fx, fy)
    if f > 1e-9:  # the contact force, drawn from the tip, log-scaled length
        k = 3.0 * math.log1p(f) / f
        cv.line(x, y, x + fx * k, y + fy * k, FORCE, width=3)
    cv.disk(x, y, 0.4, ROBOT)
    return cv.img


def save_png(img: np.ndarray, path) -> None:
    """Write an RGB array as PNG (Pillow, which matplotlib brings)."""
    from PIL import Image

    Image.fromarray(img).save(path)
