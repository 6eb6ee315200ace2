"""The mobile robot of the paper's Section 4 in a walled maze (Figs. 5 and 6), on PyBullet.

State (x, y), four compass actions of one unit each, 16 range beams over 360 degrees, walls from
configuration. The open maze and the critical-region maze are two configurations of this world.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pybullet as pb
from gymnasium import spaces

from . import raster
from .base import BulletWorld, with_overrides
from .params import WorldParams, rects

Rect = tuple[float, float, float, float]

# North, East, South, West (REP 103: x east, y north)
COMPASS = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))
COMPASS_NAMES = ("N", "E", "S", "W")


class MazeWorld(BulletWorld):
    """A mobile robot in a walled maze; one action moves one unit N, E, S or W."""

    def __init__(
        self, params: WorldParams | None = None, render_mode: str | None = None, **overrides: Any
    ) -> None:
        params = with_overrides(params or WorldParams(), overrides)
        if params.world == "peg_in_hole":
            raise ValueError("MazeWorld needs world: open_maze or critical_maze")
        super().__init__(params, render_mode)
        p = params
        self.x0, self.y0, self.width, self.height = self._extent()
        self.walls: list[Rect] = self._layout()
        self._blocked_memo: dict[tuple[float, float, float, float], bool] = {}
        self._scan_memo: dict[tuple[float, float], np.ndarray] = {}
        for r in self.walls:
            self._box(*r)
        self.goal = rects(list(p.goal), "goal")[0]
        self.start_region = rects(list(p.start), "start")[0]
        self.starts = self._lattice_in(self.start_region)
        if not self.starts:
            raise ValueError(
                f"start = {list(p.start)}: no free position (every lattice point of the region "
                f"is inside or within robot_radius = {p.robot_radius} of a wall)"
            )
        if not self._inside(self.goal):
            raise ValueError(
                f"goal = {list(p.goal)} lies outside the maze size {[self.width, self.height]}"
            )
        self.action_space = spaces.Discrete(4)
        self._n_actions = 4
        L = self.unit
        self.observation_space = spaces.Dict(
            {
                "pose": spaces.Box(
                    min(self.x0, self.y0) * L, max(self.bounds[2:]) * L, (2,), np.float64
                ),
                "ranges": spaces.Box(0.0, p.beam_range * L, (p.n_beams,), np.float64),
            }
        )
        angles = np.arange(p.n_beams) * (2 * math.pi / max(p.n_beams, 1))
        self.beam_dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self._x, self._y = self.starts[0]
        self._moves = [(dx * p.step, dy * p.step) for dx, dy in COMPASS]
        self._ranges = np.full(p.n_beams, p.beam_range)

    # -- geometry ------------------------------------------------------------------------------
    def _extent(self) -> tuple[float, float, float, float]:
        """Where the maze lies: its lower-left corner and its width and height (units)."""
        return 0.0, 0.0, float(self.params.size[0]), float(self.params.size[1])

    @property
    def bounds(self) -> Rect:
        """The maze's extent (x0, y0, x1, y1) in units, inside its outer walls."""
        return self.x0, self.y0, self.x0 + self.width, self.y0 + self.height

    def _layout(self) -> list[Rect]:
        p = self.params
        W, H, t = self.width, self.height, 1.0
        walls = [(-t, -t, W + t, 0.0), (-t, H, W + t, H + t), (-t, 0.0, 0.0, H), (W, 0.0, W + t, H)]
        walls += rects(list(p.walls), "walls")
        if p.barrier_y >= 0:
            if len(p.opening) != 2:
                raise ValueError(f"opening must be [x0, x1] when barrier_y is set, got {p.opening}")
            o0, o1 = p.opening
            if not o1 > o0:
                raise ValueError(f"opening = {list(p.opening)} must have x1 > x0")
            if o1 - o0 >= W:
                raise ValueError(
                    f"opening = {list(p.opening)} is {o1 - o0} wide: not narrower than the "
                    f"barrier (maze width {W})"
                )
            if o0 < 0 or o1 > W:
                raise ValueError(f"opening = {list(p.opening)} lies outside the barrier [0, {W}]")
            if not (0 < p.barrier_y and p.barrier_y + p.barrier_thickness < H):
                raise ValueError(f"barrier_y = {p.barrier_y} puts the barrier outside the maze")
            y0, y1 = p.barrier_y, p.barrier_y + p.barrier_thickness
            if o0 > 0:
                walls.append((0.0, y0, o0, y1))
            if o1 < W:
                walls.append((o1, y0, W, y1))
        return walls

    def _inside(self, r: Rect) -> bool:
        b = self.bounds
        return r[0] >= b[0] and r[1] >= b[1] and r[2] <= b[2] and r[3] <= b[3]

    def is_free(self, x: float, y: float) -> bool:
        """True when a robot centred at (x, y) units overlaps no wall (exact, rectangles): its
        distance to every wall exceeds its radius (inside a wall the distance is 0)."""
        r = self.params.robot_radius
        for x0, y0, x1, y1 in self.walls:
            dx = max(x0 - x, 0.0, x - x1)
            dy = max(y0 - y, 0.0, y - y1)
            if dx * dx + dy * dy <= r * r:
                return False
        return True

    def _lattice_in(self, r: Rect) -> list[tuple[float, float]]:
        """Free lattice points (cell centres, spacing = step) inside a region."""
        s = self.params.step
        xs = [self.x0 + s * (i + 0.5) for i in range(math.floor(self.width / s))]
        ys = [self.y0 + s * (j + 0.5) for j in range(math.floor(self.height / s))]
        return [
            (x, y)
            for x in xs
            for y in ys
            if r[0] <= x <= r[2] and r[1] <= y <= r[3] and self.is_free(x, y)
        ]

    def occupancy(self, res: float = 0.5) -> tuple[np.ndarray, float, float, float]:
        """The walls as an occupancy grid: (occupied[row, col] with rows along y, x0, y0, res),
        world units, covering the maze and its outer walls. A cell is occupied when its centre
        lies inside a wall."""
        x0, y0 = -1.0, -1.0
        nx = math.ceil((self.width + 2.0) / res)
        ny = math.ceil((self.height + 2.0) / res)
        cx = x0 + (np.arange(nx) + 0.5) * res
        cy = y0 + (np.arange(ny) + 0.5) * res
        gx, gy = np.meshgrid(cx, cy)
        occ = np.zeros(gx.shape, dtype=bool)
        for wx0, wy0, wx1, wy1 in self.walls:
            occ |= (gx >= wx0) & (gx <= wx1) & (gy >= wy0) & (gy <= wy1)
        return occ, x0, y0, res

    def in_goal(self, x: float, y: float) -> bool:
        g = self.goal
        return g[0] <= x <= g[2] and g[1] <= y <= g[3]

    # -- motion and sensing (PyBullet ray casts) -----------------------------------------------
    def blocked(self, x: float, y: float, dx: float, dy: float) -> bool:
        """Would a move by (dx, dy) units from (x, y) touch a wall? Three parallel rays, the
        robot's centre line and its two sides, each extended by the radius.

        The walls never move, so answers are memoised per (position, move): positions stay on
        the start lattice, so after a few thousand ray casts every step is a lookup.
        """
        key = (x, y, dx, dy)
        hit = self._blocked_memo.get(key)
        if hit is None:
            if len(self._blocked_memo) > 200_000:
                self._blocked_memo.clear()
            hit = self._blocked_memo[key] = self._cast_move(x, y, dx, dy)
        return hit

    def _cast_move(self, x: float, y: float, dx: float, dy: float) -> bool:
        r = self.params.robot_radius
        n = math.hypot(dx, dy)
        ux, uy = dx / n, dy / n
        ex, ey = x + dx + ux * r, y + dy + uy * r
        px, py = -uy * r, ux * r
        froms = [[x, y, 0.0], [x + px, y + py, 0.0], [x - px, y - py, 0.0]]
        tos = [[ex, ey, 0.0], [ex + px, ey + py, 0.0], [ex - px, ey - py, 0.0]]
        hits = pb.rayTestBatch(froms, tos, physicsClientId=self._cid)
        return any(h[0] >= 0 for h in hits)

    def _scan(self) -> np.ndarray:
        """The range ring at the current position (memoised like ``blocked``)."""
        key = (self._x, self._y)
        r = self._scan_memo.get(key)
        if r is None:
            if len(self._scan_memo) > 200_000:  # off-lattice use: keep memory bounded
                self._scan_memo.clear()
            r = self._scan_memo[key] = self._cast_scan()
            r.flags.writeable = False
        return r

    def _cast_scan(self) -> np.ndarray:
        p = self.params
        if p.n_beams == 0:
            return np.zeros(0)
        x, y = self.pos
        R = p.beam_range
        froms = [[x, y, 0.0]] * p.n_beams
        tos = [[x + R * c, y + R * s, 0.0] for c, s in self.beam_dirs.tolist()]
        hits = pb.rayTestBatch(froms, tos, physicsClientId=self._cid)
        return np.array([R * h[2] if h[0] >= 0 else R for h in hits])

    @property
    def pos(self) -> np.ndarray:
        """The robot's position, world units."""
        return np.array([self._x, self._y])

    def pose_of(self, x: float, y: float) -> np.ndarray:
        """The pose (m) the world reports at (x, y) units."""
        L = self.unit
        return np.array([x * L, y * L])

    def move(self, x: float, y: float, action: int) -> tuple[float, float, bool]:
        """Where ``action`` takes the robot from (x, y) units: (x', y', bumped). Changes
        nothing (``step`` is this plus the state): the motion is a pure function of position
        and action, so a headless fast path can table it (``tdavq_ros.fast``)."""
        dx, dy = self._moves[action]
        if self.blocked(x, y, dx, dy):
            return x, y, True
        return x + dx, y + dy, False

    def _obs(self) -> dict[str, np.ndarray]:
        return {"pose": self.pose_of(self._x, self._y), "ranges": self._ranges * self.unit}

    def _info(self, bump: bool) -> dict[str, Any]:
        return {
            "goal": self.in_goal(self._x, self._y),
            "bump": bump,
            "steps": self.steps,
            "position": (self._x, self._y),
        }

    # -- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a trial at a random free lattice point of the start region.

        options: ``start`` = (x, y) units for an exact start, or ``start_region`` =
        (x0, y0, x1, y1) units to sample from instead of the configured region.
        """
        super().reset(seed=seed)
        options = options or {}
        if "start" in options:
            x, y = (float(v) for v in options["start"])
            if not self.is_free(x, y) or not self._inside((x, y, x, y)):
                raise ValueError(f"start = {[x, y]} is not a free position of the maze")
            self._x, self._y = x, y
        else:
            cands = self.starts
            if "start_region" in options:
                cands = self._lattice_in(rects(list(options["start_region"]), "start_region")[0])
                if not cands:
                    raise ValueError(
                        f"start_region = {list(options['start_region'])} has no free position"
                    )
            self._x, self._y = cands[int(self.np_random.integers(len(cands)))]
        self.steps = 0
        self._ranges = self._scan()
        return self._obs(), self._info(False)

    def step(self, action: int):
        self._x, self._y, bump = self.move(self._x, self._y, self._check_action(action))
        self.steps += 1
        self._ranges = self._scan()
        truncated = self.steps >= self.params.max_steps
        return self._obs(), 0.0, False, truncated, self._info(bump)

    def glide(self, dx: float, dy: float, substep: float = 0.05) -> bool:
        """Continuous motion by (dx, dy) units, as a real base moves (the realistic sim): in
        substeps of at most ``substep`` units, each taken whole if the robot stays free of the
        walls, else along one axis only (sliding), else not at all. True when a wall stopped
        any part of it (a contact). The range ring is not updated (``observation``)."""
        n = max(1, math.ceil(math.hypot(dx, dy) / substep))
        sx, sy = dx / n, dy / n
        x, y, contact = self._x, self._y, False
        for _ in range(n):
            if self.is_free(x + sx, y + sy):
                x, y = x + sx, y + sy
                continue
            contact = True
            if sx and self.is_free(x + sx, y):
                x += sx
            elif sy and self.is_free(x, y + sy):
                y += sy
        self._x, self._y = x, y
        return contact

    def observation(self, scan: bool = True) -> dict[str, np.ndarray]:
        """The observation at the current position (SI); ``scan``: its range ring cast again
        (after ``glide``), else the last one."""
        if scan:
            self._ranges = self._scan()
        return self._obs()

    def render(self) -> np.ndarray:
        """Top-down RGB: walls, goal, start region, robot and its range beams."""
        return raster.draw_maze(self)

    def shortest_path(self, start: tuple[float, float] | None = None) -> int:
        """Fewest actions from a start (default: every start of the region, the minimum) to
        the goal, by breadth-first search with the world's own motion check."""
        from collections import deque

        starts = [start] if start is not None else self.starts
        s = self.params.step
        seen = {tuple(np.round(st, 6)) for st in starts}
        q = deque((tuple(st), 0) for st in starts)
        while q:
            (x, y), d = q.popleft()
            if self.in_goal(x, y):
                return d
            for dx, dy in COMPASS:
                if self.blocked(x, y, dx * s, dy * s):
                    continue
                nxt = (round(x + dx * s, 6), round(y + dy * s, 6))
                if nxt not in seen:
                    seen.add(nxt)
                    q.append((nxt, d + 1))
        return -1
