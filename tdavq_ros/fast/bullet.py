"""The peg world's step compiled, through PyBullet's C API: ``PegInHoleWorld.push``, ``_read``
and ``_si`` line for line (``sim_bridge/peg.py``), with each ``pybullet`` call replaced by the C
calls ``pybullet.c`` makes for it, in the same order and with the same arguments.

The world hands over what the step needs (``PegInHoleWorld.fast_physics``): the client handle
and the C functions' addresses (``sim_bridge.bullet_capi``) as ``wp``, its state and constants
as ``ws`` (indices below), its moves. This layer imports neither pybullet nor the simulator.

C functions are called through their addresses (``_c``: an LLVM call through a pointer), so the
compiled code holds no address and numba's disk cache stays valid across processes. Pointers and
C ints travel as int64. From ``SharedMemoryPublic.h`` (bullet3 3.2.x):

- the statuses: CMD_ACTUAL_STATE_UPDATE_COMPLETED = 21 and
  CMD_CONTACT_POINT_INFORMATION_COMPLETED = 39 (``EnumSharedMemoryServerStatus``; a step's
  status only selects what pybullet reports, as here nothing);
- ``struct b3ContactInformation``: an int count, then (offset 8) a pointer to the points;
- ``struct b3ContactPointData``: 5 ints, then from byte 24 doubles: position on A (3), on B (3),
  the normal on B (3), distance, normal force, friction force 1, 2, direction 1 (3), 2 (3);
  176 bytes.

``Route.of`` checks these against pybullet's own answers (``PegInHoleWorld.fast_physics``'s
probe) before the route is used.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

import tdavq_ros.fast.kernel as _k
import tdavq_ros.fast.tile_kernel as _tk

# wp: the handle, then sim_bridge.bullet_capi.FUNCTIONS' addresses in its order
(HANDLE, CAN_SUBMIT, SUBMIT, STATUS_TYPE, INIT_STEP, POSE_INIT, POSE_LIN_VEL, POSE_ANG_VEL,
 STATE_INIT, STATE_GET, CONTACT_INIT, CONTACT_FILTER_A, CONTACT_GET, N_WP) = range(14)  # fmt: skip
# ws: the world's state (what push/_read write), then its constants
(TX, TY, FX, FY, MZ, CONTACT, DEPTH, STEPS, LO_X, HI_X, HI_Y, INV_DT, PEG_L, HOLE_L, HOLE_R,
 UNIT, PEG, N_WS) = range(18)  # fmt: skip
STATE_DONE, CONTACTS_DONE = 21, 39
POINT = 176  # sizeof(b3ContactPointData)
# push's returns: 0, NOT_CONNECTED, or -(100 + a status that was not the one expected)
NOT_CONNECTED = -1
PHYSICS = -1000  # the trial loops' return for a failed command: PHYSICS + push's code

_P = ir.IntType(8).as_pointer()
_I32, _I64 = ir.IntType(32), ir.IntType(64)


def _caller(ret: str, args: str):
    """An intrinsic ``f(address, *args)`` calling the C function at ``address`` with C types
    ``args`` ('p' pointer, 'i' int) returning ``ret`` ('p', 'i' or 'v'), all as int64."""
    ll = {"p": _P, "i": _I32, "v": ir.VoidType()}

    def codegen(context, builder, sig, llargs):
        fnty = ir.FunctionType(ll[ret], [ll[a] for a in args])
        fn = builder.inttoptr(llargs[0], fnty.as_pointer())
        cargs = [
            builder.inttoptr(v, _P) if a == "p" else builder.trunc(v, _I32)
            for v, a in zip(llargs[1:], args)
        ]
        r = builder.call(fn, cargs)
        if ret == "p":
            return builder.ptrtoint(r, _I64)
        if ret == "i":
            return builder.sext(r, _I64)
        return context.get_constant(types.int64, 0)

    sig = types.int64(*([types.int64] * (len(args) + 1)))
    if len(args) == 1:
        return intrinsic(lambda typingctx, f, a: (sig, codegen))
    if len(args) == 2:
        return intrinsic(lambda typingctx, f, a, b: (sig, codegen))
    return intrinsic(lambda typingctx, f, a, b, c, d, e, g, h, i: (sig, codegen))


_c_p = _caller("p", "p")
_c_pp = _caller("p", "pp")
_c_pi = _caller("p", "pi")
_c_i = _caller("i", "p")
_c_ipp = _caller("i", "pp")
_c_vpi = _caller("v", "pi")
_c_vpp = _caller("v", "pp")
_c_state = _caller("i", "pppppppp")


@intrinsic
def _f64_at(typingctx, addr):
    """The double at a C address."""

    def codegen(context, builder, sig, llargs):
        return builder.load(builder.inttoptr(llargs[0], ir.DoubleType().as_pointer()))

    return types.float64(types.int64), codegen


@njit(cache=True)
def _submit(wp, cmd):
    """b3SubmitClientCommandAndWaitStatus, then b3GetStatusType: the status's type."""
    return _c_i(wp[STATUS_TYPE], _c_pp(wp[SUBMIT], wp[HANDLE], cmd))


@njit(cache=True)
def _pose(wp, info, peg):
    """pybullet_internalGetBasePositionAndOrientation's query: its status's type; on success
    the position's address (``actualStateQ``) is in ``info[2]``."""
    status = _c_pp(wp[SUBMIT], wp[HANDLE], _c_pi(wp[STATE_INIT], wp[HANDLE], peg))
    s = _c_i(wp[STATUS_TYPE], status)
    if s == STATE_DONE:
        _c_state(wp[STATE_GET], status, 0, 0, 0, 0, info.ctypes.data + 16, 0, 0)
    return s


@njit(cache=True)
def _contacts(wp, info, peg):
    """pybullet_getContactPointData(bodyA=peg)'s query: (its status's type, the number of
    points); on success the points' address is in ``info[1]``."""
    cmd = _c_p(wp[CONTACT_INIT], wp[HANDLE])
    _c_vpi(wp[CONTACT_FILTER_A], cmd, peg)
    s = _submit(wp, cmd)
    if s != CONTACTS_DONE:
        return s, 0
    _c_vpp(wp[CONTACT_GET], wp[HANDLE], info.ctypes.data)
    return s, np.int64(np.int32(info[0] & 0xFFFFFFFF))


@njit(cache=True)
def push(wp, ws, vel, info, dx, dy):
    """PegInHoleWorld.push(dx, dy) with its _read, on the world's ``ws``: 0, or NOT_CONNECTED,
    or -(100 + the status) when a command's status was not the one pybullet.c expects."""
    h = wp[HANDLE]
    if _c_i(wp[CAN_SUBMIT], h) != 1:  # getPhysicsClient's check, before each pybullet call
        return NOT_CONNECTED
    # -- push ------------------------------------------------------------------------------------
    tx, ty = ws[TX] + dx, ws[TY] + dy
    lo_x, hi_x, hi_y = ws[LO_X], ws[HI_X], ws[HI_Y]
    cx = lo_x if tx < lo_x else hi_x if tx > hi_x else tx
    cy = hi_y if ty > hi_y else ty
    inv_dt = ws[INV_DT]
    vel[0], vel[1], vel[2] = (cx - ws[TX]) * inv_dt, (cy - ws[TY]) * inv_dt, 0.0
    vel[3], vel[4], vel[5] = 0.0, 0.0, 0.0
    peg = np.int64(ws[PEG])
    cmd = _c_pi(wp[POSE_INIT], h, peg)  # pybullet_resetBaseVelocity
    v = vel.ctypes.data
    _c_ipp(wp[POSE_LIN_VEL], cmd, v)
    _c_ipp(wp[POSE_ANG_VEL], cmd, v + 24)
    _submit(wp, cmd)
    _submit(wp, _c_p(wp[INIT_STEP], h))  # pybullet_stepSimulation (its status only reported)
    # -- _read -----------------------------------------------------------------------------------
    ox, oy = ws[TX], ws[TY]
    s = _pose(wp, info, peg)  # pybullet_getBasePositionAndOrientation
    if s != STATE_DONE:
        return -(100 + s)
    ws[TX] = tx = _f64_at(info[2])
    ws[TY] = ty = _f64_at(info[2] + 8)
    wy = oy + ws[PEG_L]
    fx = fy = mz = 0.0
    touching = False
    s, n_points = _contacts(wp, info, peg)  # pybullet_getContactPointData(bodyA=peg)
    if s != CONTACTS_DONE:
        return -(100 + s)
    base = info[1]
    for i in range(n_points):
        p = base + i * POINT + 24  # the doubles (see the layout above)
        fn = _f64_at(p + 8 * 10)
        if fn <= 0.0:
            continue
        touching = True
        n0, n1 = _f64_at(p + 8 * 6), _f64_at(p + 8 * 7)
        f1, f2 = _f64_at(p + 8 * 11), _f64_at(p + 8 * 12)
        d10, d11 = _f64_at(p + 8 * 13), _f64_at(p + 8 * 14)
        d20, d21 = _f64_at(p + 8 * 16), _f64_at(p + 8 * 17)
        gx = fn * n0 - f1 * d10 - f2 * d20
        gy = fn * n1 - f1 * d11 - f2 * d21
        px, py = _f64_at(p) - ox, _f64_at(p + 8) - wy
        fx += gx
        fy += gy
        mz += px * gy - py * gx
    ws[FX], ws[FY], ws[MZ] = fx, fy, mz
    ws[CONTACT] = 1.0 if touching else 0.0
    hl, hr = ws[HOLE_L], ws[HOLE_R]
    ws[DEPTH] = -ty if (ty < 0.0 and hl < tx < hr) else 0.0
    ws[STEPS] += 1.0
    return 0


@njit(cache=True)
def push_many(wp, ws, vel, info, moves, acts):
    """``push`` for each action of ``acts`` (the world's step alone: ``bench_steps.py``);
    0, or the first failed push's code."""
    for a in acts:
        r = push(wp, ws, vel, info, moves[a, 0], moves[a, 1])
        if r != 0:
            return r
    return 0


@njit(cache=True)
def _si(ws):
    """PegInHoleWorld._si: tip x, y (m), Fx, Fy (N), Mz (N m)."""
    L = ws[UNIT]
    return ws[TX] * L, ws[TY] * L, ws[FX] * L, ws[FY] * L, ws[MZ] * L * L


@njit(cache=True)
def peg_trial(wp, ws, vel, info, moves, u, iv, fv, ci, cf, tf, xb, axes,
              q, visits, wslot, wrows, wq, wz, cc, chalf2, rs):  # fmt: skip
    """FastPeg's loop compiled: ``world.fast_step(u)`` (push, _read, _si) then ``peg_step``,
    from action ``u`` until peg_step returns below 0 (returned), or a PyBullet command fails
    (PHYSICS + push's code)."""
    while True:
        r = push(wp, ws, vel, info, moves[u, 0], moves[u, 1])
        if r != 0:
            return PHYSICS + r
        px, py, fx, fy, mz = _si(ws)
        u = _k.peg_step(px, py, fx, fy, mz, iv, fv, ci, cf, tf, xb, axes,
                        q, visits, wslot, wrows, wq, wz, cc, chalf2, rs)  # fmt: skip
        if u < 0:
            return u


@njit(cache=True)
def tile_peg_trial(wp, ws, vel, info, moves, u, iv, fv, ci, cf, tf, xb, inv, low, tile,
                   offsets, hi, strides, base, w, z, touched, act, inact, f, f2, qbuf,
                   rs):  # fmt: skip
    """TilePeg's loop compiled, as ``peg_trial`` with ``tile_peg_step``."""
    while True:
        r = push(wp, ws, vel, info, moves[u, 0], moves[u, 1])
        if r != 0:
            return PHYSICS + r
        px, py, fx, fy, mz = _si(ws)
        u = _tk.tile_peg_step(px, py, fx, fy, mz, iv, fv, ci, cf, tf, xb, inv, low, tile,
                              offsets, hi, strides, base, w, z, touched, act, inact, f, f2,
                              qbuf, rs)  # fmt: skip
        if u < 0:
            return u


@njit(cache=True)
def probe(wp, info, peg):
    """The peg's position and contact count through the C API, changing nothing (``_read``'s
    two queries): (x, y, count, the first status that was not the one expected, or 0)."""
    if _c_i(wp[CAN_SUBMIT], wp[HANDLE]) != 1:
        return 0.0, 0.0, -1, NOT_CONNECTED
    s = _pose(wp, info, peg)
    if s != STATE_DONE:
        return 0.0, 0.0, -1, s
    x, y = _f64_at(info[2]), _f64_at(info[2] + 8)
    s, n_points = _contacts(wp, info, peg)
    if s != CONTACTS_DONE:
        return x, y, -1, s
    return x, y, n_points, 0


class Route:
    """A peg world's step through the C API: the arrays the compiled loops take, and the
    world's state handed over at a trial's start (``begin``) and taken back at its end
    (``end``). ``Route.of(world)`` builds one, or says why not (a string)."""

    def __init__(self, world: Any, spec: dict[str, Any]) -> None:
        self.world = world
        self._current = spec["current"]
        self.wp = np.array(spec["handles"], dtype=np.int64)
        self.ws = np.zeros(N_WS)
        ws = self.ws
        ws[LO_X], ws[HI_X], ws[HI_Y] = spec["limits"]
        ws[INV_DT], ws[PEG_L] = spec["inv_dt"], spec["peg_l"]
        ws[UNIT], ws[PEG] = spec["unit"], spec["peg"]
        ws[HOLE_L], ws[HOLE_R] = spec["hole"]
        self.moves = np.array(spec["moves"], dtype=float)
        self.vel = np.zeros(6)
        self.info = np.zeros(3, dtype=np.int64)  # b3ContactInformation, then actualStateQ
        #: the loops' first five arguments
        self.args = (self.wp, self.ws, self.vel, self.info, self.moves)

    @classmethod
    def of(cls, world: Any) -> Route | str:
        """The route for ``world`` (its ``fast_physics``), checked against the probe pybullet
        answered: the same position, bit for bit, and the same number of contact points."""
        if os.environ.get("TDAVQ_BULLET_CAPI", "1") == "0":
            return "TDAVQ_BULLET_CAPI=0"
        spec = getattr(world, "fast_physics", lambda: {"why": "the world has no fast_physics"})()
        if "why" in spec:
            return spec["why"]
        route = cls(world, spec)
        got = probe(route.wp, route.info, int(spec["peg"]))
        if got[3] != 0 or got[:3] != tuple(spec["probe"]):
            return f"the C API's answers {got} differ from pybullet's {spec['probe']}"
        return route

    def begin(self) -> np.ndarray:
        """The world's state into ``ws`` (after its reset): what ``fast_adopt`` hands back, so
        that a trial whose first command fails leaves the world as it found it. Raises, as
        pybullet does, when the world's client is no longer the one the route was built on
        (closed): its handle is then freed memory."""
        if self._current() != self.wp[HANDLE]:
            raise RuntimeError("Not connected to physics server (the world's client is closed)")
        ws, w = self.ws, self.world
        ws[TX], ws[TY] = (float(v) for v in w.tip)
        ws[FX], ws[FY], ws[MZ] = (float(v) for v in w.wrench)
        ws[CONTACT], ws[DEPTH], ws[STEPS] = float(w.touching), w.depth(), w.steps
        return ws

    def end(self, code: int) -> tuple[float, float, float, float, float]:
        """The state back into the world; the last observation (``_si``). Raises when the loop
        ended on a failed command (``code`` below PHYSICS)."""
        ws = self.ws
        self.world.fast_adopt(float(ws[TX]), float(ws[TY]),
                              (float(ws[FX]), float(ws[FY]), float(ws[MZ])),
                              bool(ws[CONTACT]), float(ws[DEPTH]), int(ws[STEPS]))  # fmt: skip
        if code <= PHYSICS:
            r = code - PHYSICS
            raise RuntimeError(
                "PyBullet's client is not connected"
                if r == NOT_CONNECTED
                else f"a PyBullet command answered status {-r - 100}"
            )
        return tuple(float(v) for v in _si(ws))
