"""The paper's simulated worlds on PyBullet (DIRECT mode), as Gymnasium environments.

- ``MazeWorld`` plays the mobile robot of Section 4: state (x, y), four compass actions of one
  unit each, 16 range beams over 360 degrees, walls from configuration. The open maze (Fig. 5)
  and the critical-region maze (Fig. 6, a barrier with a narrow opening) are two configurations.
- ``PegInHoleWorld`` plays the 2-D peg of Section 5: eight directions at constant speed, contact
  force/torque from PyBullet's contact points, insertion depth.

The worlds know nothing of TD-AVQ: ``step`` returns reward 0.0 and ``terminated=False``; the facts a
task needs (goal, bump, contact, inserted) are in ``info``; ``truncated`` is set at ``max_steps``.
Geometry is in world units; observations are SI (``unit`` metres per world unit).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pybullet as pb
from gymnasium import spaces

from sim_bridge import raster
from sim_bridge.params import WorldParams, rects

Rect = tuple[float, float, float, float]

# North, East, South, West (REP 103: x east, y north)
COMPASS = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))
COMPASS_NAMES = ("N", "E", "S", "W")
PEG_CROWN = 0.1  # units: the peg's bottom rises this much from the tip to its corners


class _BulletWorld(gym.Env):
    """A private PyBullet client in DIRECT mode, closed with the env."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, params: WorldParams, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.params = params
        self.render_mode = render_mode
        self.unit = params.unit
        self._cid = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, 0, physicsClientId=self._cid)
        self.steps = 0

    def _box(self, x0: float, y0: float, x1: float, y1: float, z: float = 1.0) -> int:
        shape = pb.createCollisionShape(
            pb.GEOM_BOX,
            halfExtents=[(x1 - x0) / 2, (y1 - y0) / 2, z / 2],
            physicsClientId=self._cid,
        )
        return pb.createMultiBody(
            0, shape, -1, [(x0 + x1) / 2, (y0 + y1) / 2, 0.0], physicsClientId=self._cid
        )

    def _check_action(self, action: Any) -> int:
        if type(action) is int and 0 <= action < self._n_actions:
            return action
        n = self.action_space.n
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise ValueError(f"action must be an integer in [0, {n}), got {action!r}")
        if not 0 <= int(action) < n:
            raise ValueError(f"action {action} out of range [0, {n})")
        return int(action)

    def close(self) -> None:
        if self._cid is not None and self._cid >= 0:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = -1

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


class MazeWorld(_BulletWorld):
    """A mobile robot in a walled maze; one action moves one unit N, E, S or W."""

    def __init__(
        self, params: WorldParams | None = None, render_mode: str | None = None, **overrides: Any
    ) -> None:
        params = _with(params or WorldParams(), overrides)
        if params.world == "peg_in_hole":
            raise ValueError("MazeWorld needs world: open_maze or critical_maze")
        super().__init__(params, render_mode)
        p = params
        self.width, self.height = p.size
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
        if not self._inside(self.goal, margin=0.0):
            raise ValueError(f"goal = {list(p.goal)} lies outside the maze size {list(p.size)}")
        self.action_space = spaces.Discrete(4)
        self._n_actions = 4
        L = self.unit
        self.observation_space = spaces.Dict(
            {
                "pose": spaces.Box(0.0, max(p.size) * L, (2,), np.float64),
                "ranges": spaces.Box(0.0, p.beam_range * L, (p.n_beams,), np.float64),
            }
        )
        angles = np.arange(p.n_beams) * (2 * math.pi / max(p.n_beams, 1))
        self.beam_dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self._x, self._y = self.starts[0]
        self._moves = [(dx * p.step, dy * p.step) for dx, dy in COMPASS]
        self._ranges = np.full(p.n_beams, p.beam_range)
        self._last_bump = False

    # -- geometry ------------------------------------------------------------------------------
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

    def _inside(self, r: Rect, margin: float) -> bool:
        return (
            r[0] >= -margin
            and r[1] >= -margin
            and r[2] <= self.width + margin
            and r[3] <= self.height + margin
        )

    def is_free(self, x: float, y: float) -> bool:
        """True when a robot centred at (x, y) units overlaps no wall (exact, rectangles)."""
        r = self.params.robot_radius
        for x0, y0, x1, y1 in self.walls:
            dx = max(x0 - x, 0.0, x - x1)
            dy = max(y0 - y, 0.0, y - y1)
            if dx * dx + dy * dy <= r * r or (x0 < x < x1 and y0 < y < y1):
                return False
        return True

    def _lattice_in(self, r: Rect) -> list[tuple[float, float]]:
        """Free lattice points (cell centres, spacing = step) inside a region."""
        s = self.params.step
        xs = [s * (i + 0.5) for i in range(math.floor(self.width / s))]
        ys = [s * (j + 0.5) for j in range(math.floor(self.height / s))]
        return [
            (x, y)
            for x in xs
            for y in ys
            if r[0] <= x <= r[2] and r[1] <= y <= r[3] and self.is_free(x, y)
        ]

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

    def _obs(self) -> dict[str, np.ndarray]:
        L = self.unit
        return {"pose": np.array([self._x * L, self._y * L]), "ranges": self._ranges * L}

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
            if not self.is_free(x, y) or not self._inside((x, y, x, y), 0.0):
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
        self._last_bump = False
        self._ranges = self._scan()
        return self._obs(), self._info(False)

    def step(self, action: int):
        a = self._check_action(action)
        dx, dy = self._moves[a]
        x, y = self._x, self._y
        bump = self.blocked(x, y, dx, dy)
        if not bump:
            self._x, self._y = x + dx, y + dy
        self.steps += 1
        self._last_bump = bump
        self._ranges = self._scan()
        truncated = self.steps >= self.params.max_steps
        return self._obs(), 0.0, False, truncated, self._info(bump)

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


class PegInHoleWorld(_BulletWorld):
    """A 2-D peg held by a force-limited position controller above a surface with a hole.

    Frames: x to the right, y up (along the peg), z out of the plane. The peg's position is its
    tip (bottom centre). The wrench is what the environment applies to the peg, summed over
    PyBullet's contact points (normal and friction), expressed in the peg's frame about the
    wrist (the peg's top centre): pressing down on the surface gives Fy > 0; in free space the
    wrench is exactly zero. Insertion depth is how far the tip is below the surface (y = 0).
    """

    def __init__(
        self, params: WorldParams | None = None, render_mode: str | None = None, **overrides: Any
    ) -> None:
        params = _with(params or WorldParams(world="peg_in_hole"), overrides)
        if params.world != "peg_in_hole":
            raise ValueError("PegInHoleWorld needs world: peg_in_hole")
        self._validate(params)
        super().__init__(params, render_mode)
        p = params
        self.W, self.H = p.workspace
        self.peg_w, self.peg_l = p.peg_size
        self.gap = p.hole_width + p.clearance  # the hole's actual width
        hl, hr = p.hole_x - self.gap / 2, p.hole_x + self.gap / 2
        self.hole = (hl, hr)
        d, c, z = p.hole_depth, p.hole_chamfer, 4.0
        self.blocks = [
            self._hull([(0.0, -d), (hl, -d), (hl, -c), (hl - c, 0.0), (0.0, 0.0)], z),
            self._hull([(hr, -d), (self.W, -d), (self.W, 0.0), (hr + c, 0.0), (hr, -c)], z),
            self._box(hl, -d - 1.0, hr, -d, z),
        ]
        # The peg's frame has its origin at the tip (bottom centre). Its bottom is crowned by
        # PEG_CROWN units so that on a flat surface it touches at the tip alone: the wrench is
        # then well defined (a flat face on a plane has no unique contact force distribution,
        # and PyBullet would report an arbitrary Mz).
        hw, c = self.peg_w / 2, PEG_CROWN
        self.peg_outline = [(-hw, c), (0.0, 0.0), (hw, c), (hw, self.peg_l), (-hw, self.peg_l)]
        verts = [[x, y, s] for x, y in self.peg_outline for s in (-1.0, 1.0)]
        shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=verts, physicsClientId=self._cid)
        self.peg = pb.createMultiBody(
            1.0, shape, -1, [p.hole_x, 10.0, 0.0], physicsClientId=self._cid
        )
        for b in [*self.blocks, self.peg]:
            pb.changeDynamics(
                b,
                -1,
                lateralFriction=p.friction,
                restitution=0.0,
                linearDamping=0.0,
                angularDamping=0.0,
                physicsClientId=self._cid,
            )
        # The arm is a stiff velocity-controlled positioner: each step the peg is given the
        # commanded velocity and the contact solver stops whatever penetrates. Stopping the
        # peg's effective mass m from speed v in one step takes m v / dt: m is set so that this
        # blocked-push force equals max_force (N). Zero inertia locks the orientation (the
        # gripper holds the peg upright); extruded walls keep it in the plane.
        speed = p.step / p.dt  # units / s
        f_int = p.max_force / self.unit  # internal force unit: kg * unit / s^2 = unit N
        self.peg_mass = f_int * p.dt / speed
        pb.changeDynamics(
            self.peg,
            -1,
            mass=self.peg_mass,
            localInertiaDiagonal=[0, 0, 0],
            physicsClientId=self._cid,
        )
        # contacts are generated up to one step ahead (speculative contacts), so a step of a
        # whole unit into a surface stops at it instead of tunnelling and recovering
        pb.setPhysicsEngineParameter(
            fixedTimeStep=p.dt,
            numSolverIterations=20,
            contactBreakingThreshold=1.5 * p.step,
            physicsClientId=self._cid,
        )
        self.action_space = spaces.Discrete(8)
        self._n_actions = 8
        L = self.unit
        fb = 100.0 * p.max_force  # far beyond any contact force the arm can produce
        wb = np.array([fb, fb, fb * self.peg_l * L])
        self.observation_space = spaces.Dict(
            {
                "pose": spaces.Box(
                    np.array([0.0, -p.hole_depth * L]),
                    np.array([self.W * L, self.H * L]),
                    (2,),
                    np.float64,
                ),
                "wrench": spaces.Box(-wb, wb, (3,), np.float64),
                "depth": spaces.Box(0.0, p.hole_depth * L, (1,), np.float64),
            }
        )
        self.dirs = [(math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)) for k in range(8)]
        self._moves = [(c * p.step, s * p.step) for c, s in self.dirs]
        self._limits = (self.peg_w / 2, self.W - self.peg_w / 2, self.H - self.peg_l)
        self._inv_dt = 1.0 / p.dt
        self._tx, self._ty = p.hole_x, 10.0
        self._wrench = (0.0, 0.0, 0.0)  # internal units
        self._contact = False
        self._depth = 0.0

    @staticmethod
    def _validate(p: WorldParams) -> None:
        w, length = p.peg_size
        W, H = p.workspace
        if w > p.hole_width + p.clearance:
            raise ValueError(
                f"peg_size width {w} cannot fit the hole: hole_width + clearance = "
                f"{p.hole_width + p.clearance}"
            )
        gap = p.hole_width + p.clearance
        if not (gap / 2 + p.hole_chamfer < p.hole_x < W - gap / 2 - p.hole_chamfer):
            raise ValueError(f"hole_x = {p.hole_x} puts the hole outside the workspace width {W}")
        if p.insert_depth > min(p.hole_depth, length):
            raise ValueError(
                f"insert_depth = {p.insert_depth} exceeds the hole depth "
                f"{p.hole_depth} or the peg length {length}"
            )
        if p.hole_chamfer >= p.hole_depth:
            raise ValueError(f"hole_chamfer = {p.hole_chamfer} must be less than hole_depth")
        x0, y0, x1, y1 = rects(list(p.peg_start), "peg_start")[0]
        if x0 < w / 2 or x1 > W - w / 2 or y0 <= 0 or y1 + length > H:
            raise ValueError(
                f"peg_start = {list(p.peg_start)}: the peg ({w} x {length}) must start above the "
                f"surface and inside the workspace ({W} x {H}): tip x in [{w / 2}, {W - w / 2}], "
                f"tip y in (0, {H - length}]"
            )

    def _hull(self, pts: list[tuple[float, float]], z: float) -> int:
        verts = [[x, y, s * z / 2] for x, y in pts for s in (-1, 1)]
        shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=verts, physicsClientId=self._cid)
        return pb.createMultiBody(0, shape, -1, [0, 0, 0], physicsClientId=self._cid)

    @property
    def tip(self) -> np.ndarray:
        """The peg's tip (bottom centre), world units."""
        return np.array([self._tx, self._ty])

    def _read(self) -> None:
        cid = self._cid
        pos, _ = pb.getBasePositionAndOrientation(self.peg, physicsClientId=cid)
        self._tx, self._ty = tx, ty = pos[0], pos[1]
        wy = ty + self.peg_l  # the wrist: the peg's top centre (tx, wy)
        fx = fy = mz = 0.0
        touching = False
        for cp in pb.getContactPoints(bodyA=self.peg, physicsClientId=cid):
            fn = cp[9]
            if fn <= 0.0:  # a speculative contact ahead of the peg, not touching
                continue
            touching = True
            n, f1, d1, f2, d2 = cp[7], cp[10], cp[11], cp[12], cp[13]
            # on the peg (body A): the normal force along the normal on B (pointing to A),
            # friction opposite to PyBullet's lateral directions (which are B's)
            gx = fn * n[0] - f1 * d1[0] - f2 * d2[0]
            gy = fn * n[1] - f1 * d1[1] - f2 * d2[1]
            px, py = cp[5][0] - tx, cp[5][1] - wy
            fx += gx
            fy += gy
            mz += px * gy - py * gx
        # the orientation is locked upright, so the peg frame is the world frame
        self._wrench = (fx, fy, mz)
        self._contact = touching
        hl, hr = self.hole
        self._depth = -ty if (ty < 0.0 and hl < tx < hr) else 0.0

    @property
    def wrench(self) -> np.ndarray:
        """The last wrench (Fx, Fy, Mz) in internal units (see _obs for SI)."""
        return np.array(self._wrench)

    def depth(self) -> float:
        """Insertion depth (units): how far the tip is below the surface, inside the hole."""
        return self._depth

    def _obs(self) -> dict[str, np.ndarray]:
        L = self.unit
        fx, fy, mz = self._wrench
        return {
            "pose": np.array([self._tx * L, self._ty * L]),
            "wrench": np.array([fx * L, fy * L, mz * L * L]),  # -> N, N, N m
            "depth": np.array([self._depth * L]),
        }

    def _info(self, bump: bool) -> dict[str, Any]:
        return {
            "contact": self._contact,
            "inserted": self._depth >= self.params.insert_depth,
            "bump": bump,
            "steps": self.steps,
            "position": (self._tx, self._ty),
            "depth_units": self._depth,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Place the peg at random (tip uniform in ``peg_start``), or at ``options['start']``."""
        super().reset(seed=seed)
        options = options or {}
        if "start" in options:
            tx, ty = (float(v) for v in options["start"])
        else:
            x0, y0, x1, y1 = self.params.peg_start
            tx, ty = float(self.np_random.uniform(x0, x1)), float(self.np_random.uniform(y0, y1))
        pb.resetBasePositionAndOrientation(
            self.peg, [tx, ty, 0.0], [0, 0, 0, 1], physicsClientId=self._cid
        )
        pb.resetBaseVelocity(self.peg, [0, 0, 0], [0, 0, 0], physicsClientId=self._cid)
        self.steps = 0
        self._tx, self._ty = tx, ty
        self._wrench = (0.0, 0.0, 0.0)
        self._contact = False
        self._depth = 0.0
        return self._obs(), self._info(False)

    def step(self, action: int):
        a = self._check_action(action)
        dx, dy = self._moves[a]
        tx, ty = self._tx + dx, self._ty + dy
        lo_x, hi_x, hi_y = self._limits
        cx = lo_x if tx < lo_x else hi_x if tx > hi_x else tx
        cy = hi_y if ty > hi_y else ty
        bump = cx != tx or cy != ty
        inv_dt = self._inv_dt
        pb.resetBaseVelocity(
            self.peg,
            [(cx - self._tx) * inv_dt, (cy - self._ty) * inv_dt, 0.0],
            [0.0, 0.0, 0.0],
            physicsClientId=self._cid,
        )
        pb.stepSimulation(physicsClientId=self._cid)
        self._read()
        self.steps += 1
        truncated = self.steps >= self.params.max_steps
        return self._obs(), 0.0, False, truncated, self._info(bump)

    def render(self) -> np.ndarray:
        """Top-down (side) RGB: surface with the hole and its chamfers, the peg, the force."""
        return raster.draw_peg(self)


def _with(params: WorldParams, overrides: dict[str, Any]) -> WorldParams:
    if not overrides:
        return params
    return WorldParams.from_dict({**params.to_dict(), **overrides})


def make_world(params: WorldParams, render_mode: str | None = None) -> _BulletWorld:
    """The world a parameter set describes."""
    if params.world == "peg_in_hole":
        return PegInHoleWorld(params, render_mode)
    return MazeWorld(params, render_mode)


def from_param_file(path: str, render_mode: str | None = None, **overrides: Any) -> _BulletWorld:
    """The world of a task file's ``tdavq_sim`` section, with overrides (the runner's hook)."""
    p = WorldParams.from_file(path)
    return make_world(_with(p, overrides), render_mode)
