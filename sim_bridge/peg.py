"""The 2-D peg-in-hole of the paper's Section 5 (Fig. 9), on PyBullet.

Eight directions at constant speed, the contact force/torque from PyBullet's contact points, the
insertion depth.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pybullet as pb
from gymnasium import spaces

from . import bullet_capi, raster
from .base import BulletWorld, with_overrides
from .params import WorldParams, rects

PEG_CROWN = 0.1  # units: the peg's bottom rises this much from the tip to its corners


class PegInHoleWorld(BulletWorld):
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
        params = with_overrides(params or WorldParams(world="peg_in_hole"), overrides)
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
        # PyBullet multiplies the two bodies' coefficients: the blocks' 1 makes the contact's
        # coefficient the peg's, ``friction`` (both at ``friction`` gave friction squared)
        for b, mu in [*((b, 1.0) for b in self.blocks), (self.peg, p.friction)]:
            pb.changeDynamics(
                b,
                -1,
                lateralFriction=mu,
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
        # exact zeros on the axes: cos(3 pi / 2) = -1.8e-16 made a straight-down push at the
        # left limit a clamped move, reported as a bump
        self.dirs = [
            tuple(0.0 if abs(v) < 1e-12 else v for v in (math.cos(a), math.sin(a)))
            for a in (k * math.pi / 4 for k in range(8))
        ]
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

    def occupancy(self, res: float = 0.5) -> tuple[np.ndarray, float, float, float]:
        """The surface, the hole (with its chamfers) and its bottom as an occupancy grid in the
        peg's plane: (occupied[row, col] with rows along y, x0, y0, res), world units. A cell
        is occupied when its centre lies in the solid, its boundary included (as the maze's)."""
        p = self.params
        d, c = p.hole_depth, p.hole_chamfer
        hl, hr = self.hole
        x0, y0 = 0.0, -d - 1.0
        nx = math.ceil(self.W / res)
        ny = math.ceil((self.H - y0) / res)
        gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * res, y0 + (np.arange(ny) + 0.5) * res)
        below = (gy >= -d) & (gy <= 0.0)
        widen = np.clip(gy + c, 0.0, None)  # the chamfer opens the mouth by 1 per unit of height
        occ = below & ((gx <= hl - widen) | (gx >= hr + widen))
        occ |= (gy >= -d - 1.0) & (gy <= -d) & (gx >= hl) & (gx <= hr)
        return occ, x0, y0, res

    @property
    def tip(self) -> np.ndarray:
        """The peg's tip (bottom centre), world units."""
        return np.array([self._tx, self._ty])

    def _read(self) -> None:
        cid = self._cid
        # PyBullet finds the contacts before it moves the bodies: their points belong to the
        # pose the step started from, so the moment's lever arm is taken from that pose
        ox, oy = self._tx, self._ty
        pos, _ = pb.getBasePositionAndOrientation(self.peg, physicsClientId=cid)
        self._tx, self._ty = tx, ty = pos[0], pos[1]
        wy = oy + self.peg_l  # the wrist: the peg's top centre (ox, wy), when they touched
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
            px, py = cp[5][0] - ox, cp[5][1] - wy
            fx += gx
            fy += gy
            mz += px * gy - py * gx
        # the orientation is locked upright, so the peg frame is the world frame
        self._wrench = (fx, fy, mz)
        self._contact = touching
        hl, hr = self.hole
        self._depth = -ty if (ty < 0.0 and hl < tx < hr) else 0.0

    @property
    def touching(self) -> bool:
        """The peg touched something in the last physics step (a contact force)."""
        return self._contact

    def observation(self) -> dict[str, np.ndarray]:
        """The observation now (SI): pose, wrench, depth."""
        return self._obs()

    @property
    def wrench(self) -> np.ndarray:
        """The last wrench (Fx, Fy, Mz) in internal units (see _obs for SI)."""
        return np.array(self._wrench)

    def depth(self) -> float:
        """Insertion depth (units): how far the tip is below the surface, inside the hole."""
        return self._depth

    def _si(self) -> tuple[float, float, float, float, float]:
        """Tip x, y (m) and the wrench Fx, Fy (N), Mz (N m): the observation's numbers."""
        L = self.unit
        fx, fy, mz = self._wrench
        return self._tx * L, self._ty * L, fx * L, fy * L, mz * L * L

    def _obs(self) -> dict[str, np.ndarray]:
        x, y, fx, fy, mz = self._si()
        return {
            "pose": np.array([x, y]),
            "wrench": np.array([fx, fy, mz]),
            "depth": np.array([self._depth * self.unit]),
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
        # PyBullet keeps a teleported body's contact manifolds: a trial that ended touching the
        # hole's wall pushed the next trial's peg sideways with that old contact's force (seen:
        # 2 units in 2 straight-down steps). Away from everything, a collision pass drops them.
        far = [tx, self.H + 1000.0, 0.0]
        pb.resetBasePositionAndOrientation(self.peg, far, [0, 0, 0, 1], physicsClientId=self._cid)
        pb.performCollisionDetection(physicsClientId=self._cid)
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
        bump = self.push(*self._moves[a])
        self.steps += 1
        truncated = self.steps >= self.params.max_steps
        return self._obs(), 0.0, False, truncated, self._info(bump)

    def fast_step(self, action: int) -> tuple[float, float, float, float, float]:
        """``step(action)`` for the compiled fast path (``tdavq_ros.fast``), whose kernel
        checks its own actions: the same physics and step count, and of the observation only
        what the task reads, the numbers of ``_obs`` (``_si``): tip x, y (m), Fx, Fy (N),
        Mz (N m)."""
        self.push(*self._moves[action])
        self.steps += 1
        return self._si()

    def fast_physics(self) -> dict[str, Any]:
        """What the fast path needs to run ``fast_step`` compiled, through PyBullet's C API
        (``tdavq_ros.fast.bullet``): the client handle and the C functions' addresses
        (``bullet_capi``), the constants ``push`` and ``_read`` use, a probe to check the route
        against (the peg's position and contact count, asked through pybullet now) and
        ``current()``, the client's handle at the time of asking (0 once disconnected).
        ``{"why": reason}`` instead when the route cannot be used."""
        names = ("fast_step", "push", "_read", "_si")  # what the compiled step stands in for
        own = all(getattr(type(self), n) is getattr(PegInHoleWorld, n) for n in names)
        if not own or set(names) & vars(self).keys():
            return {"why": f"{type(self).__name__} changes fast_step, push, _read or _si"}
        handles = bullet_capi.connect(self._cid)
        if isinstance(handles, str):
            return {"why": handles}
        cid = self._cid
        pos, _ = pb.getBasePositionAndOrientation(self.peg, physicsClientId=cid)
        contacts = len(pb.getContactPoints(bodyA=self.peg, physicsClientId=cid))
        return {
            "handles": handles,
            "limits": self._limits,
            "inv_dt": self._inv_dt,
            "peg_l": self.peg_l,
            "hole": self.hole,
            "unit": self.unit,
            "peg": self.peg,
            "moves": self._moves,
            "probe": (pos[0], pos[1], contacts),
            "current": functools.partial(bullet_capi.current, cid),
        }

    def fast_adopt(self, tx: float, ty: float, wrench: tuple[float, float, float],
                   contact: bool, depth: float, steps: int) -> None:  # fmt: skip
        """Take the state the compiled ``fast_step`` loop left (what ``_read`` would have)."""
        self._tx, self._ty, self._wrench = tx, ty, wrench
        self._contact, self._depth, self.steps = contact, depth, steps

    def push(self, dx: float, dy: float) -> bool:
        """One physics step towards the tip + (dx, dy) units (the workspace limits clamp it):
        the arm's velocity for it, the contacts solved. True when a limit clamped the move
        (the world's bump; contacts are in ``info``/``_contact``). ``step`` is a push of one
        action; the realistic sim pushes by what its lagging base moved."""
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
        return bump

    def render(self) -> np.ndarray:
        """Top-down (side) RGB: surface with the hole and its chamfers, the peg, the force."""
        return raster.draw_peg(self)
