"""The peg's compiled step through PyBullet's C API (tdavq_ros.fast.bullet, sim_bridge.bullet_capi)
moves the world as pybullet's Python calls do, bit for bit, and refuses, by name, every case it
cannot vouch for.

The expected values come from the world's own ``push`` (pybullet's Python functions, which share
no code with the compiled step beyond the physics engine both drive).
"""

from __future__ import annotations

import struct

import numpy as np
import pybullet as pb
import pytest

from sim_bridge import bullet_capi
from tdavq_ros.training import run_config

pytest.importorskip("numba", reason="the [fast] extra is not installed")
from tdavq_ros import fast
from tdavq_ros.fast import bullet


@pytest.fixture
def worlds():
    cfg = run_config.load("peg_in_hole")
    a, b = cfg.make_world(), cfg.make_world()
    yield a, b
    a.close()
    b.close()


def state(w):
    return (w._tx, w._ty, *w._wrench, w._contact, w._depth, w.steps)


def test_the_c_route_steps_the_peg_as_pybullets_python_calls_bit_for_bit(worlds):
    ref, c = worlds
    route = bullet.Route.of(c)
    assert isinstance(route, bullet.Route), route
    rng = np.random.default_rng(7)
    hl, hr = ref.hole
    touched = several = inserted = 0
    for trial in range(40):
        # starts above the hole's mouth half the time, so that the peg meets the chamfers,
        # the walls and the bottom, with one or several contact points
        start = (float(rng.uniform(hl - 1.0, hr + 1.0)), float(rng.uniform(0.5, 3.0)))
        opts = {"start": start} if trial % 2 else None
        ref.reset(seed=trial, options=opts)
        c.reset(seed=trial, options=opts)
        ws = route.begin()
        for _ in range(150):
            u = int(rng.choice(8, p=[0.1, 0.1, 0.05, 0.1, 0.1, 0.1, 0.35, 0.1]))
            ref.push(*ref._moves[u])
            ref.steps += 1
            code = bullet.push(route.wp, ws, route.vel, route.info, *route.moves[u])
            assert code == 0
            route.end(code)
            assert state(c) == state(ref)
            n = len(pb.getContactPoints(bodyA=ref.peg, physicsClientId=ref._cid))
            touched += ref._contact
            several += n > 1
            inserted += ref._depth > 0
    # the comparison covered the contact loop's every branch and the depth rule
    assert touched > 1000 and several > 300 and inserted > 300, (touched, several, inserted)


def test_the_fast_path_takes_the_c_route_and_can_be_told_not_to(worlds, monkeypatch):
    w, _ = worlds
    cfg = run_config.load("peg_in_hole")
    for c in (cfg, cfg.replace(learner_kind="tiles")):
        assert isinstance(fast.path(w, c.make_task(), c.make_agent(0), 10).route, bullet.Route)
    monkeypatch.setenv("TDAVQ_BULLET_CAPI", "0")
    assert fast.path(w, cfg.make_task(), cfg.make_agent(0), 10).route == "TDAVQ_BULLET_CAPI=0"


@pytest.mark.parametrize("kind", ["tdavq", "grid", "tiles"])
def test_whole_peg_runs_are_the_same_through_the_c_api_and_the_python_calls(kind, monkeypatch):
    """The fast path through pybullet's Python calls (the route refused) and through the C API:
    the same trial log and the same learner and world left behind."""
    from test_fast import assert_same_run

    from tdavq_ros.fast import run_state
    from tdavq_ros.training.runner import train

    cfg = run_config.load("peg_in_hole").replace(max_steps=150)
    if kind != "tdavq":
        cfg = cfg.replace(learner_kind=kind)
    out = []
    for capi in ("0", "1"):
        monkeypatch.setenv("TDAVQ_BULLET_CAPI", capi)
        world = cfg.make_world()
        try:
            route = fast.path(world, cfg.make_task(), cfg.make_agent(0), 10).route
            assert isinstance(route, str) == (capi == "0"), route
            agent, res = train(cfg, seed=1, trials=12, world=world, use_fast=True)
            out.append((res, run_state(agent, world)))
            out[-1][1]["world"] = state(world)
        finally:
            world.close()
    assert sum(r.steps for r in out[0][0]) > 1000
    assert_same_run(*out)


def test_the_route_refuses_what_it_cannot_vouch_for(worlds):
    w, other = worlds

    class Lagging(type(w)):
        def push(self, dx, dy):
            return super().push(dx / 2, dy / 2)

    class Noisy(type(w)):  # a fast_step of its own, beside a step of its own
        def step(self, action):
            return super().step(action)

        def fast_step(self, action):
            x, *rest = super().fast_step(action)
            return (x + 1e-3, *rest)

    for cls in (Lagging, Noisy):
        assert f"{cls.__name__} changes fast_step, push" in bullet.Route.of(cls.__new__(cls))
    w.push = w.push
    assert "changes fast_step, push, _read or _si" in bullet.Route.of(w)
    del w.push
    spec = w.fast_physics()
    wrong = {**spec, "probe": (spec["probe"][0] + 1e-12, *spec["probe"][1:])}
    w.fast_physics = lambda: wrong
    assert "differ from pybullet's" in bullet.Route.of(w)
    del w.fast_physics
    assert "no fast_physics" in bullet.Route.of(object())
    assert "no connected client at id 1023" in bullet_capi.connect(1023)
    assert "outside pybullet's table" in bullet_capi.connect(1024)
    assert bullet_capi.current(1023) == 0


def test_a_closed_client_is_never_called(worlds):
    w, _ = worlds
    route = bullet.Route.of(w)
    assert bullet_capi.current(w._cid) == route.wp[bullet.HANDLE]  # the premise
    cid = w._cid
    pb.disconnect(physicsClientId=cid)
    w._cid = -1
    assert bullet_capi.current(cid) == 0
    with pytest.raises(RuntimeError, match="Not connected to physics server"):
        route.begin()


def test_a_failed_command_stops_the_loop_and_names_the_status(worlds):
    """...and leaves the world as its reset left it, not as the route's last trial did."""
    w, _ = worlds
    route = bullet.Route.of(w)
    w.reset(seed=0, options={"start": (3.0, 0.5)})
    ws = route.begin()
    for _ in range(5):  # pressed into the surface: a wrench and a contact in the route
        assert bullet.push(route.wp, ws, route.vel, route.info, 0.0, -0.5) == 0
    assert ws[bullet.CONTACT] == 1.0 and ws[bullet.FY] != 0.0
    route.end(0)
    w.reset(seed=1)
    after_reset = state(w)
    ws = route.begin()
    ws[bullet.PEG] = 999.0  # no such body: the state query fails as pybullet's would
    with pytest.raises(pb.error, match="GetBasePositionAndOrientation failed"):
        pb.getBasePositionAndOrientation(999, physicsClientId=w._cid)
    code = bullet.push(route.wp, ws, route.vel, route.info, 0.0, -0.5)
    # CMD_ACTUAL_STATE_UPDATE_FAILED: the enum's entry after ..._COMPLETED (21)
    assert code == -(100 + 22)
    with pytest.raises(RuntimeError, match="answered status 22"):
        route.end(bullet.PHYSICS + code)
    assert state(w)[2:] == after_reset[2:]  # wrench, contact, depth, steps: the reset's


def test_the_symbol_reader_names_what_it_cannot_read(tmp_path):
    junk = tmp_path / "junk.so"
    junk.write_bytes(b"not an ELF file at all" * 10)
    with pytest.raises(OSError, match="not a 64-bit little-endian ELF"):
        bullet_capi._symbols(str(junk), {"x"})
    with pytest.raises(OSError, match=r"lacks \['no_such_symbol'\]"):
        bullet_capi._symbols(pb.__file__, {"no_such_symbol", bullet_capi.TABLE})
    # a stripped file: an ELF64 header (Elf64_Ehdr, 64 bytes) whose one section is not a
    # symbol table
    head = bytearray(64)
    head[:6] = b"\x7fELF\x02\x01"
    struct.pack_into("<Q", head, 0x28, 64)  # e_shoff: the section headers right after it
    struct.pack_into("<HH", head, 0x3A, 64, 1)  # e_shentsize, e_shnum
    stripped = tmp_path / "stripped.so"
    stripped.write_bytes(bytes(head) + bytes(64))  # one SHT_NULL section header
    with pytest.raises(OSError, match="no symbol table"):
        bullet_capi._symbols(str(stripped), {"main"})


def test_a_cache_older_than_the_code_it_calls_is_dropped(tmp_path):
    """numba keys a cached function on its own file: the caller's cache must go when a file
    it calls into is newer, and only then."""
    import os

    from tdavq_ros.fast.cache import DEPENDS, drop_stale

    for name in ("a", "b", "c"):
        (tmp_path / f"{name}.py").write_text("")
    (tmp_path / "__pycache__").mkdir()
    index = {m: tmp_path / "__pycache__" / f"{m}.f-1.py311.nbi" for m in ("b", "c")}
    for f in index.values():
        f.write_text("")
    os.utime(tmp_path / "a.py", (2000, 2000))
    os.utime(index["b"], (1000, 1000))  # older than a.py, which b calls into: stale
    os.utime(index["c"], (3000, 3000))  # newer than a.py: kept
    depends = {"b": ("a",), "c": ("a",)}
    assert drop_stale(tmp_path, depends) == [index["b"].name]
    assert not index["b"].exists() and index["c"].exists()
    assert drop_stale(tmp_path / "nowhere", depends) == []
    # a source gone missing stops nothing (the import of the fast path must not fail)
    assert drop_stale(tmp_path, {"c": ("gone",), "b": ("a",)}) == []
    # the real table names, for every compiled module, each compiled module it imports
    # (read from the sources), and theirs in turn
    import re
    from pathlib import Path

    folder = Path(fast.__file__).parent
    src = {f.stem: f.read_text() for f in folder.glob("*.py")}
    compiled = {m for m, text in src.items() if "@njit" in text}
    pattern = r"(?:from \.(\w+) import|import tdavq_ros\.fast\.(\w+) as)"
    direct = {m: {a or b for a, b in re.findall(pattern, src[m])} & compiled for m in compiled}

    def closure(m, seen=()):
        return set().union(*({d} | closure(d, (*seen, m)) for d in direct[m] if d not in seen))

    for m in compiled:
        assert closure(m) <= set(DEPENDS.get(m, ())), (m, closure(m))
    assert closure("bullet") == {"kernel", "tile_kernel", "rng"}
