"""The worlds' geometry against independent computations written here: the walls of a maze from
its numbers, exact clearance, lattices, occupancy grids, the three-ray move check and the range
ring by slab-method ray casting (not PyBullet), breadth-first shortest paths, the random starts
from the same seed, the peg's checks at their edges, and the pictures pixel by pixel."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pybullet as pb
import pytest

from sim_bridge import raster
from sim_bridge.maze import COMPASS, MazeWorld
from sim_bridge.params import WorldParams
from sim_bridge.peg import PegInHoleWorld

ROOM = dict(size=[6.0, 4.0], walls=[2.0, 0.0, 3.0, 2.0], goal=[5.0, 3.0, 6.0, 4.0],
            start=[0.0, 0.0, 6.0, 4.0], robot_radius=0.25, n_beams=8, beam_range=5.0)  # fmt: skip


def outer(W: float, H: float) -> list[tuple[float, float, float, float]]:
    """The four outer walls, one unit thick, as the maze's doc says."""
    return [(-1.0, -1.0, W + 1.0, 0.0), (-1.0, H, W + 1.0, H + 1.0), (-1.0, 0.0, 0.0, H),
            (W, 0.0, W + 1.0, H)]  # fmt: skip


def clear(walls, r: float, x: float, y: float) -> bool:
    """A disc of radius r at (x, y) overlaps no rectangle: distance to each box > r."""
    for x0, y0, x1, y1 in walls:
        dx, dy = max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)
        if math.hypot(dx, dy) <= r:
            return False
    return True


def ray(walls, ax: float, ay: float, bx: float, by: float) -> float | None:
    """First hit along a->b as a fraction in [0, 1) (slab method), None for no hit. A ray that
    only touches a box (along a face, through a corner, ending on it) is a tie that PyBullet
    answers either way (seen: a ray along one face counted, along another not), so the tests
    keep clear of ties; here a touch is no hit."""
    best = None
    for x0, y0, x1, y1 in walls:
        lo, hi = 0.0, 1.0
        for a, d, w0, w1 in ((ax, bx - ax, x0, x1), (ay, by - ay, y0, y1)):
            if d == 0.0:
                if not w0 < a < w1:
                    lo, hi = 1.0, 0.0
                continue
            t0, t1 = sorted(((w0 - a) / d, (w1 - a) / d))
            lo, hi = max(lo, t0), min(hi, t1)
        if lo < hi and lo < 1.0 and (best is None or lo < best):
            best = lo
    return best


@pytest.fixture
def room():
    w = MazeWorld(**ROOM)
    yield w
    w.close()


# -- the maze's layout and its checks --------------------------------------------------------


def test_a_maze_built_from_keywords_has_the_walls_of_its_numbers(room):
    assert (room.width, room.height) == (6.0, 4.0)
    assert room.walls == [*outer(6.0, 4.0), (2.0, 0.0, 3.0, 2.0)]
    assert room.goal == (5.0, 3.0, 6.0, 4.0) and room.start_region == (0.0, 0.0, 6.0, 4.0)
    assert room.action_space.n == 4
    L = room.unit
    assert room.observation_space["pose"].high.tolist() == [6.0 * L, 6.0 * L]
    assert room.observation_space["ranges"].shape == (8,)
    assert room.observation_space["ranges"].high.tolist() == [5.0 * L] * 8
    # the robot stands on the first start before any reset, its ring at full range
    assert room.pos.tolist() == list(room.starts[0])
    assert room._ranges.tolist() == [5.0] * 8
    # beam k points at 2 pi k / n
    k = np.arange(8)
    want = np.stack([np.cos(2 * np.pi * k / 8), np.sin(2 * np.pi * k / 8)], axis=1)
    np.testing.assert_allclose(room.beam_dirs, want, atol=1e-12)


def test_the_critical_maze_barrier_leaves_the_opening():
    p = WorldParams.from_dict({"world": "critical_maze", "size": [50.0, 30.0], "barrier_y": 14.0,
                               "opening": [40.0, 41.0], "start": [1.0, 0.0, 11.0, 1.0],
                               "goal": [0.0, 29.0, 50.0, 30.0]})  # fmt: skip
    w = MazeWorld(p)
    assert w.walls == [*outer(50.0, 30.0), (0.0, 14.0, 40.0, 15.0), (41.0, 14.0, 50.0, 15.0)]
    w.close()
    # an opening at either end leaves one piece only
    for opening, piece in (([0.0, 3.0], (3.0, 14.0, 50.0, 15.0)),
                           ([47.0, 50.0], (0.0, 14.0, 47.0, 15.0))):  # fmt: skip
        w = MazeWorld(p, opening=opening)
        assert w.walls == [*outer(50.0, 30.0), piece], opening
        w.close()


CRITICAL = dict(world="critical_maze", size=[10.0, 10.0], barrier_y=4.0, opening=[4.0, 5.0],
                start=[0.0, 0.0, 10.0, 1.0], goal=[0.0, 9.0, 10.0, 10.0])  # fmt: skip


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(opening=[4.0]), "opening must be [x0, x1] when barrier_y is set, got (4.0,)"),
        (dict(opening=[5.0, 5.0]), "opening = [5.0, 5.0] must have x1 > x0"),
        (dict(opening=[0.0, 10.0]),
         "opening = [0.0, 10.0] is 10.0 wide: not narrower than the barrier (maze width 10.0)"),
        (dict(opening=[-0.5, 1.0]), "opening = [-0.5, 1.0] lies outside the barrier [0, 10.0]"),
        (dict(opening=[9.0, 10.5]), "opening = [9.0, 10.5] lies outside the barrier [0, 10.0]"),
        (dict(barrier_y=0.0), "barrier_y = 0.0 puts the barrier outside the maze"),
        (dict(barrier_y=9.0), "barrier_y = 9.0 puts the barrier outside the maze"),  # 9 + 1 = H
        (dict(goal=[0.0, 9.0, 10.5, 10.0]),
         "goal = [0.0, 9.0, 10.5, 10.0] lies outside the maze size [10.0, 10.0]"),
        (dict(goal=[0.0, -0.5, 1.0, 1.0]),
         "goal = [0.0, -0.5, 1.0, 1.0] lies outside the maze size [10.0, 10.0]"),
        (dict(start=[4.0, 3.9, 5.0, 4.0], barrier_y=3.0),
         "start = [4.0, 3.9, 5.0, 4.0]: no free position (every lattice point of the region is "
         "inside or within robot_radius = 0.25 of a wall)"),
        (dict(world="peg_in_hole"), "MazeWorld needs world: open_maze or critical_maze"),
    ],
)  # fmt: skip
def test_an_impossible_maze_is_refused_with_its_numbers(kw, message):
    with pytest.raises(ValueError) as e:
        MazeWorld(WorldParams.from_dict({**CRITICAL, **kw}))
    assert str(e.value) == message


def test_a_maze_at_its_edges_is_accepted():
    for kw in (dict(opening=[0.5, 9.5]), dict(barrier_y=8.9), dict(goal=[0.0, 0.0, 10.0, 10.0])):
        w = MazeWorld(WorldParams.from_dict({**CRITICAL, **kw}))
        w.close()
    with pytest.raises(ValueError) as e:
        MazeWorld(render_mode="human")
    assert str(e.value) == "render_mode must be None or 'rgb_array', got 'human'"
    assert MazeWorld(render_mode="rgb_array").render_mode == "rgb_array"


def test_clearance_is_exact_at_the_radius(room):
    # wall (2, 0)-(3, 2): a robot of radius 0.25 touching its left face at x = 1.75 is not free
    assert not room.is_free(1.75, 1.0) and room.is_free(1.7499, 1.0)
    assert not room.is_free(2.5, 2.25) and room.is_free(2.5, 2.2501)  # above its top
    # diagonally off its corner (3, 2): the distance is the hypotenuse
    d = 0.25 / math.sqrt(2)
    assert not room.is_free(3.0 + 0.999 * d, 2.0 + 0.999 * d)
    assert room.is_free(3.0 + 1.001 * d, 2.0 + 1.001 * d)
    assert not room.is_free(2.5, 1.0)  # inside
    rng = np.random.default_rng(3)
    for x, y in rng.uniform(-0.5, 6.5, size=(400, 2)):
        assert room.is_free(x, y) == clear(room.walls, 0.25, x, y), (x, y)
    w = MazeWorld(**{**ROOM, "robot_radius": 0.0})  # a point robot: free up to the faces
    assert w.is_free(1.999, 1.0) and not w.is_free(2.5, 1.0)
    w.close()


def test_the_lattice_and_the_occupancy_grid(room):
    # cell centres (i + 0.5) x step inside the region, the free ones
    want = [(i + 0.5, j + 0.5) for i in range(6) for j in range(4)
            if clear(room.walls, 0.25, i + 0.5, j + 0.5)]  # fmt: skip
    assert room.starts == want and (2.5, 0.5) not in want and len(want) == 22
    assert room._lattice_in((0.5, 0.5, 1.5, 1.5)) == [
        (0.5, 0.5),
        (0.5, 1.5),
        (1.5, 0.5),
        (1.5, 1.5),
    ]
    w = MazeWorld(**{**ROOM, "step": 2.0})
    assert w.starts == [(1.0, 1.0), (1.0, 3.0), (3.0, 3.0), (5.0, 1.0), (5.0, 3.0)]  # not (3, 1)
    w.close()
    occ, x0, y0, res = room.occupancy(0.5)
    assert (x0, y0, res) == (-1.0, -1.0, 0.5) and occ.shape == (12, 16)  # (4+2)/0.5, (6+2)/0.5
    for r in range(12):
        for c in range(16):
            cx, cy = -1.0 + (c + 0.5) * 0.5, -1.0 + (r + 0.5) * 0.5
            inside = any(a <= cx <= b and lo <= cy <= hi for a, lo, b, hi in room.walls)
            assert occ[r, c] == inside, (r, c)
    assert room.occupancy(1.0)[0].shape == (6, 8)


def test_the_goal_is_a_closed_box(room):
    assert room.in_goal(5.0, 3.0) and room.in_goal(6.0, 4.0) and room.in_goal(5.5, 3.5)
    assert not room.in_goal(4.99, 3.5) and not room.in_goal(5.5, 2.99)
    assert not room.in_goal(6.01, 3.5) and not room.in_goal(5.5, 4.01)


# -- motion and sensing against slab-method rays -----------------------------------------------


def three_rays(walls, r, x, y, dx, dy) -> bool:
    """The move check as documented: the centre line and both sides, each extended by r."""
    n = math.hypot(dx, dy)
    ux, uy = dx / n, dy / n
    ex, ey = x + dx + ux * r, y + dy + uy * r
    px, py = -uy * r, ux * r
    return any(
        ray(walls, x + s * px, y + s * py, ex + s * px, ey + s * py) is not None for s in (0, 1, -1)
    )


@pytest.mark.parametrize("step", [1.0, 0.6])  # 0.6: no move ends or runs exactly on a face
def test_every_move_check_agrees_with_three_rays_cast_here(step):
    w = MazeWorld(**{**ROOM, "step": step})
    for x, y in w.starts:
        for dx, dy in COMPASS:
            want = three_rays(w.walls, 0.25, x, y, dx * step, dy * step)
            assert w.blocked(x, y, dx * step, dy * step) == want, (x, y, dx, dy)
    # a move that ends a hair from a wall still touches it: the rays reach r beyond the end
    assert w.blocked(1.0, 1.0, 0.76, 0.0) and not w.blocked(1.0, 1.0, 0.74, 0.0)
    # a side ray alone: passing a corner at less than r sideways is a touch
    assert w.blocked(1.5, 2.2, 1.0, 0.0) and not w.blocked(1.5, 2.3, 1.0, 0.0)
    w.close()


def test_the_range_ring_agrees_with_rays_cast_here(room):
    R = 5.0
    # (no beam through a wall's corner exactly: PyBullet may pass or hit a grazed corner)
    for x, y in [(0.5, 0.7), (1.5, 3.5), (4.5, 1.5), (3.5, 2.6), (0.3, 3.6)]:
        obs, _ = room.reset(options={"start": (x, y)})
        want = []
        for c, s in room.beam_dirs.tolist():
            t = ray(room.walls, x, y, x + R * c, y + R * s)
            want.append(R if t is None else R * t)
        np.testing.assert_allclose(obs["ranges"] / room.unit, want, atol=1e-5)
    w = MazeWorld(**{**ROOM, "n_beams": 0})
    obs, _ = w.reset(options={"start": (0.5, 0.5)})
    assert obs["ranges"].shape == (0,)
    w.close()


def test_a_step_moves_by_the_step_or_bumps_and_counts(room):
    obs, info = room.reset(options={"start": (1.5, 1.5)})
    assert info == {"goal": False, "bump": False, "steps": 0, "position": (1.5, 1.5)}
    L = room.unit
    obs, r, term, trunc, info = room.step(0)  # N
    assert (r, term, trunc) == (0.0, False, False)
    assert obs["pose"].tolist() == [1.5 * L, 2.5 * L] and info["position"] == (1.5, 2.5)
    obs, *_, info = room.step(1)  # E: over the wall's top (y = 2.5 > 2 + r)
    assert info["position"] == (2.5, 2.5) and not info["bump"] and info["steps"] == 2
    obs, *_, info = room.step(2)  # S into the wall: stays, bumps
    assert info["position"] == (2.5, 2.5) and info["bump"]
    obs, *_, info = room.step(3)  # W
    assert info["position"] == (1.5, 2.5) and not info["bump"]
    w = MazeWorld(**{**ROOM, "step": 0.5, "max_steps": 2})
    w.reset(options={"start": (0.5, 0.5)})
    assert w.step(1)[4]["position"] == (1.0, 0.5)  # E by half a unit
    assert w.step(0)[3] is True  # the second step is the last
    w.close()


def test_starts_are_drawn_from_the_seed_and_options_are_checked(room):
    for seed in (0, 1, 7):
        _, info = room.reset(seed=seed)
        want = room.starts[int(np.random.default_rng(seed).integers(len(room.starts)))]
        assert info["position"] == want, seed
    region = (3.0, 2.0, 6.0, 4.0)
    cands = [(x, y) for x, y in room.starts if 3.0 <= x <= 6.0 and 2.0 <= y <= 4.0]
    _, info = room.reset(seed=5, options={"start_region": region})
    assert info["position"] == cands[int(np.random.default_rng(5).integers(len(cands)))]
    with pytest.raises(ValueError) as e:
        room.reset(options={"start_region": (2.2, 0.2, 2.8, 1.8)})
    assert str(e.value) == "start_region = [2.2, 0.2, 2.8, 1.8] has no free position"
    for bad in [(2.5, 1.0), (-0.5, 1.0), (6.5, 1.0), (1.0, 4.5), (1.0, -0.5)]:
        with pytest.raises(ValueError) as e:
            room.reset(options={"start": bad})
        assert (
            str(e.value) == f"start = {[float(v) for v in bad]} is not a free position of the maze"
        )


def bfs(w: MazeWorld, start, s: float = 1.0, blocked=None) -> int:
    """Fewest moves of ``s`` to the goal, breadth first; a move is blocked by ``blocked(x, y,
    dx, dy)``, by default the three rays cast here."""
    blocked = blocked or (lambda x, y, dx, dy: three_rays(w.walls, 0.25, x, y, dx, dy))
    seen, q = {start}, deque([(start, 0)])
    while q:
        (x, y), d = q.popleft()
        if w.in_goal(x, y):
            return d
        for dx, dy in COMPASS:
            nxt = (round(x + dx * s, 6), round(y + dy * s, 6))
            if nxt not in seen and not blocked(x, y, dx * s, dy * s):
                seen.add(nxt)
                q.append((nxt, d + 1))
    return -1


def test_shortest_paths_by_a_search_written_here(room):
    for st in [(0.5, 0.5), (1.5, 0.5), (3.5, 0.5), (0.5, 3.5)]:
        assert room.shortest_path(st) == bfs(room, st), st
    assert room.shortest_path() == min(bfs(room, st) for st in room.starts) == 0  # goal start
    # (0.5, 0.5): around the wall's top, 9 moves to (5.5, 3.5)
    assert room.shortest_path((0.5, 0.5)) == 8
    shut = MazeWorld(**{**ROOM, "walls": [4.0, 2.0, 6.0, 3.0, 4.0, 3.0, 5.0, 4.0]})
    assert shut.shortest_path((0.5, 0.5)) == -1  # the goal boxed in
    shut.close()


def test_glide_slides_along_a_wall_and_stops_at_it(room):
    room.reset(options={"start": (1.0, 1.0)})
    assert room.glide(0.5, 0.0) is False and room.pos.tolist() == pytest.approx([1.5, 1.0])
    # on towards the wall's face at x = 2: it stops within a substep of x = 1.75
    assert room.glide(1.0, 0.0) is True
    x = room.pos[0]
    assert 1.7 <= x < 1.75 and room.pos[1] == pytest.approx(1.0)
    # diagonally into the face: x held, y goes on (sliding)
    assert room.glide(0.5, 0.5) is True
    assert x <= room.pos[0] < 1.75 and room.pos[1] == pytest.approx(1.5)
    room.reset(options={"start": (2.5, 2.5)})
    assert room.glide(0.5, -0.5) is True  # down onto the wall's top, sliding east
    assert room.pos[0] == pytest.approx(3.0) and 2.25 <= room.pos[1] < 2.3


# -- the peg -----------------------------------------------------------------------------------


PEG = dict(world="peg_in_hole")


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(peg_size=[4.3, 8.0]),
         "peg_size width 4.3 cannot fit the hole: hole_width + clearance = 4.2"),
        (dict(hole_x=3.1),
         "hole_x = 3.1 puts the hole outside the workspace width 64.0"),  # 2.1 + 1 chamfer
        (dict(hole_x=60.9), "hole_x = 60.9 puts the hole outside the workspace width 64.0"),
        (dict(insert_depth=8.5), "insert_depth = 8.5 exceeds the hole depth 8.0 or the peg "
         "length 8.0"),
        (dict(insert_depth=6.5, peg_size=[4.0, 6.0], peg_start=[2.0, 2.0, 62.0, 22.0]),
         "insert_depth = 6.5 exceeds the hole depth 8.0 or the peg length 6.0"),
        (dict(hole_chamfer=8.0), "hole_chamfer = 8.0 must be less than hole_depth"),
        (dict(peg_start=[1.9, 2.0, 62.0, 22.0]),
         "peg_start = [1.9, 2.0, 62.0, 22.0]: the peg (4.0 x 8.0) must start above the surface "
         "and inside the workspace (64.0 x 30.0): tip x in [2.0, 62.0], tip y in (0, 22.0]"),
        (dict(peg_start=[2.0, 2.0, 62.1, 22.0]), "peg_start = [2.0, 2.0, 62.1, 22.0]: "),
        (dict(peg_start=[2.0, 0.0, 62.0, 22.0]), "peg_start = [2.0, 0.0, 62.0, 22.0]: "),
        (dict(peg_start=[2.0, 2.0, 62.0, 22.1]), "peg_start = [2.0, 2.0, 62.0, 22.1]: "),
        (dict(world="open_maze"), "PegInHoleWorld needs world: peg_in_hole"),
    ],
)  # fmt: skip
def test_an_impossible_peg_is_refused_with_its_numbers(kw, message):
    with pytest.raises(ValueError) as e:
        PegInHoleWorld(**{**PEG, **kw})
    assert str(e.value).startswith(message), str(e.value)
    if not message.endswith(": "):
        assert str(e.value) == message


def test_a_peg_at_its_edges_is_accepted():
    for kw in (dict(peg_size=[4.2, 8.0], peg_start=[2.1, 2.0, 61.9, 22.0]),
               dict(hole_x=3.2), dict(hole_x=60.8),
               dict(insert_depth=8.0), dict(hole_chamfer=7.9),
               dict(peg_start=[2.0, 0.1, 62.0, 22.0])):  # fmt: skip
        PegInHoleWorld(**{**PEG, **kw}).close()


@pytest.fixture
def peg():
    w = PegInHoleWorld(**PEG)
    yield w
    w.close()


def test_the_peg_world_has_its_hole_spaces_and_moves(peg):
    assert peg.hole == (32.0 - 2.1, 32.0 + 2.1) and peg.gap == pytest.approx(4.2)
    assert (peg.W, peg.H, peg.peg_w, peg.peg_l) == (64.0, 30.0, 4.0, 8.0)
    assert peg.action_space.n == 8
    L = peg.unit
    pose = peg.observation_space["pose"]
    assert pose.low.tolist() == [0.0, -8.0 * L] and pose.high.tolist() == [64.0 * L, 30.0 * L]
    assert peg.observation_space["depth"].high.tolist() == [8.0 * L]
    # eight directions 45 degrees apart, one step each
    for k, (dx, dy) in enumerate(peg._moves):
        assert (dx, dy) == pytest.approx((math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)))
    assert peg._limits == (2.0, 62.0, 22.0)
    # the blocked push is max_force: m v / dt with v = step / dt
    assert peg.peg_mass * (1.0 / 0.01) / 0.01 * peg.unit == pytest.approx(20.0)


def test_the_peg_occupancy_grid_by_loops(peg):
    occ, x0, y0, res = peg.occupancy(1.0)
    assert (x0, y0, res) == (0.0, -9.0, 1.0) and occ.shape == (39, 64)
    hl, hr = peg.hole
    for r in range(39):
        for c in range(64):
            x, y = c + 0.5, -9.0 + r + 0.5
            surface = -8.0 <= y <= 0.0 and (
                x <= hl - max(y + 1.0, 0.0) or x >= hr + max(y + 1.0, 0.0)
            )
            bottom = -9.0 <= y < -8.0 and hl <= x <= hr
            assert occ[r, c] == (surface or bottom), (r, c)
    assert peg.occupancy(0.5)[0].shape == (78, 128)


def test_a_peg_start_is_drawn_from_the_seed_x_then_y(peg):
    for seed in (0, 3):
        _, info = peg.reset(seed=seed)
        g = np.random.default_rng(seed)
        x = g.uniform(2.0, 62.0)
        y = g.uniform(2.0, 22.0)
        assert info["position"] == (x, y)
        assert info == {"contact": False, "inserted": False, "bump": False, "steps": 0,
                        "position": (x, y), "depth_units": 0.0}  # fmt: skip


def test_the_limits_clamp_a_push_and_say_so(peg):
    peg.reset(options={"start": (2.5, 21.5)})
    _, _, _, trunc, info = peg.step(4)  # left by one: clamped at x = 2
    assert info["bump"] and peg.tip[0] == pytest.approx(2.0, abs=1e-6) and not trunc
    _, _, _, _, info = peg.step(2)  # up by one: clamped at y = 22
    assert info["bump"] and peg.tip[1] == pytest.approx(22.0, abs=1e-6)
    _, _, _, _, info = peg.step(6)  # down: free
    assert not info["bump"] and peg.tip[1] == pytest.approx(21.0, abs=1e-6)
    peg.reset(options={"start": (61.5, 10.0)})
    assert peg.step(0)[4]["bump"] and peg.tip[0] == pytest.approx(62.0, abs=1e-6)
    assert peg.step(4)[4]["bump"] is False


def test_a_blocked_push_meets_max_force_at_the_tip(peg):
    peg.reset(options={"start": (10.0, 0.5)})
    peg.step(6)  # down onto the surface: part of the step is free
    obs, *_, info = peg.step(6)  # and into it: the whole step is blocked
    fx, fy, mz = obs["wrench"]
    assert info["contact"] and not info["bump"]
    assert fy == pytest.approx(20.0, rel=1e-3) and abs(fx) < 1e-6
    assert abs(mz) < 1e-6  # pushed straight at the tip: no moment about the wrist above it


def test_sliding_along_the_surface_the_moment_is_friction_times_the_peg_length():
    """PyBullet finds the contact before it moves the peg: the lever arm is from the pose the
    step began at (it was from the pose after it: while sliding, 10x the true moment)."""
    peg = PegInHoleWorld(**PEG, friction=0.3)
    peg.reset(options={"start": (10.0, 0.5)})
    peg.step(6)
    peg.step(6)
    obs, *_ = peg.step(7)  # down and to the right: it slides, friction to the left at the tip
    fx, fy, mz = obs["wrench"]
    assert fx < 0.0
    # Mz = (p - wrist) x f with p the tip, peg_l below the wrist: -(-peg_l L) fx
    assert mz == pytest.approx(8.0 * peg.unit * fx, rel=0.05)
    peg.close()


def test_depth_counts_only_inside_the_hole_and_insertion_at_insert_depth(peg):
    peg.reset(options={"start": (32.0, 0.5)})
    seen = []
    for _ in range(12):
        obs, *_, info = peg.step(6)
        tx, ty = peg.tip
        want = -ty if ty < 0.0 and 29.9 < tx < 34.1 else 0.0
        assert info["depth_units"] == pytest.approx(want) and peg.depth() == info["depth_units"]
        assert obs["depth"][0] == pytest.approx(want * peg.unit)
        assert info["inserted"] == (want >= 4.0)
        seen.append(info["inserted"])
    assert seen[0] is False and seen[-1] is True  # it went in
    peg.reset(options={"start": (20.0, 0.5)})
    for _ in range(3):
        assert peg.step(6)[4]["depth_units"] == 0.0  # on the surface beside the hole


# -- pictures ----------------------------------------------------------------------------------


def test_canvas_primitives_fill_the_pixels_they_cover():
    cv = raster.Canvas(0.0, 0.0, 10.0, 5.0, 2.0)
    assert (cv.w, cv.h) == (20, 10) and (cv.img == raster.FREE).all()
    assert cv.px(0.0, 0.0) == (0.0, 10.0) and cv.px(10.0, 5.0) == (20.0, 0.0)
    cv.rect(1.0, 1.0, 3.0, 2.0, raster.WALL)  # columns 2..5, rows 6..7 (y up)
    m = (cv.img == raster.WALL).all(axis=2)
    assert m.sum() == 8 and m[6:8, 2:6].all()
    cv.rect(-5.0, -5.0, -1.0, -1.0, raster.GOAL)  # off the canvas: nothing
    assert not (cv.img == raster.GOAL).all(axis=2).any()
    cv.rect(8.0, 4.0, 20.0, 20.0, raster.GOAL)  # clipped to the canvas
    assert (cv.img == raster.GOAL).all(axis=2).sum() == 4 * 2

    cv = raster.Canvas(0.0, 0.0, 10.0, 10.0, 1.0)
    tri = [(1.0, 1.0), (9.0, 1.0), (1.0, 9.0)]
    cv.polygon(tri, raster.PEG)
    got = (cv.img == raster.PEG).all(axis=2)
    for r in range(10):
        for c in range(10):
            x, y = c + 0.5, 10 - (r + 0.5)  # the pixel centre in world coordinates
            assert got[r, c] == (x >= 1 and y >= 1 and x + y <= 10), (r, c)
    cv.polygon(list(reversed(tri)), raster.GOAL)  # either winding
    assert ((cv.img == raster.GOAL).all(axis=2) == got).all()
    cv.polygon([(20.0, 20.0), (30.0, 20.0), (20.0, 30.0)], raster.WALL)  # off the canvas
    assert not (cv.img == raster.WALL).all(axis=2).any()

    cv = raster.Canvas(0.0, 0.0, 10.0, 10.0, 1.0)
    cv.disk(5.0, 5.0, 2.0, raster.ROBOT)
    got = (cv.img == raster.ROBOT).all(axis=2)
    want = np.array([[(c + 0.5 - 5) ** 2 + (r + 0.5 - 5) ** 2 <= 4 for c in range(10)]
                     for r in range(10)])  # fmt: skip
    assert (got == want).all()
    cv.disk(50.0, 50.0, 2.0, raster.GOAL)
    assert not (cv.img == raster.GOAL).all(axis=2).any()
    cv = raster.Canvas(0.0, 0.0, 10.0, 10.0, 1.0)
    cv.disk(5.0, 5.0, 0.1, raster.ROBOT)  # at least 1.5 pixels in radius
    got = (cv.img == raster.ROBOT).all(axis=2)
    want = np.array([[(c + 0.5 - 5) ** 2 + (r + 0.5 - 5) ** 2 <= 1.5**2 for c in range(10)]
                     for r in range(10)])  # fmt: skip
    assert (got == want).all() and got.sum() == 4  # centres 0.71 away; the next ring 1.58

    cv = raster.Canvas(0.0, 0.0, 10.0, 10.0, 1.0)
    cv.line(0.5, 5.5, 9.5, 5.5, raster.BEAM)  # a horizontal line along row 4
    got = (cv.img == raster.BEAM).all(axis=2)
    assert got[4, 0:10].all() and got.sum() == 10
    cv.line(0.5, 2.7, 9.5, 2.7, raster.FORCE, width=3)  # row 7.3: rows 6, 7, 8
    got = (cv.img == raster.FORCE).all(axis=2)
    assert got[6:9, :].all() and got.sum() == 30
    cv.line(0.5, 0.5, 9.5, 9.5, raster.WALL)  # the diagonal, corner to corner
    got = (cv.img == raster.WALL).all(axis=2)
    rows, cols = np.nonzero(got)
    assert got[9, 0] and got[0, 9] and set(cols) == set(range(10))  # from corner to corner
    assert (abs(rows - (9 - cols)) <= 1).all()  # every pixel within one of the diagonal


def colour(img, cv_box, ppu, x, y):
    x0, y0, _, y1 = cv_box
    h = img.shape[0]
    return tuple(img[int(h - (y - y0) * ppu), int((x - x0) * ppu)])


def test_the_maze_picture_shows_walls_goal_start_robot_and_beams(room):
    room.reset(options={"start": (0.5, 3.5)})
    img = room.render()
    box = (-1.0, -1.0, 7.0, 5.0)
    assert img.shape == (6 * 12, 8 * 12, 3)
    assert colour(img, box, 12, 2.5, 0.5) == raster.WALL
    assert colour(img, box, 12, -0.5, 2.0) == raster.WALL  # the outer wall
    assert colour(img, box, 12, 5.5, 3.2) == raster.GOAL
    assert colour(img, box, 12, 4.0, 0.2) == raster.START
    assert colour(img, box, 12, 0.5, 3.5) == raster.ROBOT
    assert colour(img, box, 12, 0.5, 2.0) == raster.BEAM  # beam 6 points south
    assert colour(img, box, 12, 1.5, 3.5) == raster.BEAM  # beam 0 east


def test_the_peg_picture_shows_the_surface_the_hole_the_peg_and_the_force(peg):
    peg.reset(options={"start": (10.0, 0.5)})
    peg.step(6)
    img = peg.render()
    box = (-1.0, -10.0, 65.0, 31.0)
    assert img.shape == (41 * 8, 66 * 8, 3)
    assert colour(img, box, 8, 10.0, -4.0) == raster.WALL  # left of the hole
    assert colour(img, box, 8, 50.0, -4.0) == raster.WALL  # right of it
    assert colour(img, box, 8, 32.0, -4.0) == raster.FREE  # the hole
    assert colour(img, box, 8, 32.0, -8.5) == raster.WALL  # its bottom
    assert colour(img, box, 8, 29.6, -0.3) == raster.FREE  # inside the left chamfer
    assert colour(img, box, 8, 11.5, 5.0) == raster.PEG  # beside the force arrow
    assert colour(img, box, 8, 10.0, 0.0) == raster.ROBOT  # the tip
    # the force points up from the tip (the surface pushes back), log-scaled: 3 ln(1 + f)
    f = float(np.hypot(*peg.wrench[:2]))
    up = 3.0 * math.log1p(f)
    assert colour(img, box, 8, 10.0, 0.9 * up) == raster.FORCE
    peg.reset(options={"start": (10.0, 10.0)})
    img = peg.render()  # in free space: no force drawn
    assert not (img == raster.FORCE).all(axis=2).any()


# -- the edges the mutation run found untested --------------------------------------------------


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(goal=[1.0, 2.0, 3.0]), "goal must hold groups of 4 numbers (x0, y0, x1, y1), got 3"),
        (dict(start=[1.0, 2.0]), "start must hold groups of 4 numbers (x0, y0, x1, y1), got 2"),
        (dict(opening=[0.5, 10.5]),
         "opening = [0.5, 10.5] is 10.0 wide: not narrower than the barrier (maze width 10.0)"),
        (dict(goal=[-0.5, 9.0, 1.0, 10.0]),
         "goal = [-0.5, 9.0, 1.0, 10.0] lies outside the maze size [10.0, 10.0]"),
        (dict(goal=[0.0, 9.0, 1.0, 10.5]),
         "goal = [0.0, 9.0, 1.0, 10.5] lies outside the maze size [10.0, 10.0]"),
    ],
)  # fmt: skip
def test_a_malformed_maze_names_the_setting(kw, message):
    with pytest.raises(ValueError) as e:
        MazeWorld(WorldParams.from_dict({**CRITICAL, **kw}))
    assert str(e.value) == message


def test_a_barrier_low_down_or_an_opening_near_the_edge_keeps_both_pieces():
    kw = {"barrier_y": 0.5, "opening": [0.5, 1.5], "start": [0.0, 2.0, 10.0, 3.0]}
    w = MazeWorld(WorldParams.from_dict({**CRITICAL, **kw}))
    assert w.walls[4:] == [(0.0, 0.5, 0.5, 1.5), (1.5, 0.5, 10.0, 1.5)]
    w.close()
    with pytest.raises(ValueError) as e:
        MazeWorld(**{**ROOM, "start": [2.2, 0.2, 2.8, 1.8]})
    assert str(e.value).startswith("start = [2.2, 0.2, 2.8, 1.8]: no free position")


def test_half_unit_moves_lattices_and_paths():
    w = MazeWorld(**{**ROOM, "step": 0.5})
    assert len(w.starts) == sum(clear(w.walls, 0.25, 0.25 * (2 * i + 1), 0.25 * (2 * j + 1))
                                for i in range(12) for j in range(8))  # fmt: skip
    w.reset(options={"start": (0.75, 0.75)})
    assert w.step(0)[4]["position"] == (0.75, 1.25)  # N by half a unit
    # the lattice of a region larger than the maze is the maze's own (not beyond its walls)
    assert w._lattice_in((0.0, 0.0, 50.0, 50.0)) == w.starts
    # breadth-first over half-unit moves from a corner to the goal's corner (5.25, 3.25):
    # 9 right and 5 up at least, around the wall's top
    assert w.shortest_path((0.75, 0.75)) == bfs(w, (0.75, 0.75), 0.5, w.blocked)
    w.close()


def test_an_occupancy_cell_centred_on_a_wall_edge_is_occupied():
    w = MazeWorld(**{**ROOM, "walls": [1.25, 0.25, 2.25, 1.25]})  # edges on cell centres
    occ, x0, y0, res = w.occupancy()  # the default resolution: half a unit
    assert res == 0.5 and occ.shape == (12, 16)
    col = lambda x: round((x - x0) / res - 0.5)  # noqa: E731
    row = lambda y: round((y - y0) / res - 0.5)  # noqa: E731
    for x in (1.25, 1.75, 2.25):
        for y in (0.25, 0.75, 1.25):
            assert occ[row(y), col(x)], (x, y)
    assert not occ[row(1.75), col(1.75)] and not occ[row(0.75), col(2.75)]
    w.close()


@pytest.mark.parametrize("post, ray", [((2.4, 0.9, 2.6, 1.1), "centre"),
                                       ((1.8, 0.9, 1.9, 1.1), "centre, close ahead"),
                                       ((2.4, 1.15, 2.6, 1.3), "left side"),
                                       ((2.4, 0.7, 2.6, 0.85), "right side")])  # fmt: skip
def test_each_of_the_three_rays_alone_finds_a_thin_post(post, ray):
    """A post narrower than the robot, in the way of one ray only (moving east from y = 1)."""
    w = MazeWorld(**{**ROOM, "walls": list(post)})
    assert three_rays(w.walls, 0.25, 1.5, 1.0, 1.0, 0.0)  # the post is in the way
    assert w.blocked(1.5, 1.0, 1.0, 0.0), ray
    w.close()


def test_each_world_casts_in_its_own_physics_client():
    empty = MazeWorld(**{**ROOM, "walls": []})
    walled = MazeWorld(**ROOM)
    assert walled.blocked(1.5, 1.0, 1.0, 0.0) and not empty.blocked(1.5, 1.0, 1.0, 0.0)
    walled.reset(options={"start": (1.5, 1.0)})
    assert walled.observation()["ranges"][0] / walled.unit == pytest.approx(0.5, abs=1e-5)
    empty.close()
    walled.close()


def test_one_beam_and_an_observation_after_a_glide(room):
    w = MazeWorld(**{**ROOM, "n_beams": 1})
    obs, _ = w.reset(options={"start": (1.0, 1.0)})
    assert obs["ranges"] / w.unit == pytest.approx([1.0], abs=1e-5)  # east to the wall at x = 2
    w.close()
    room.reset(options={"start": (0.5, 1.0)})
    before = room.observation()["ranges"].copy()
    room.glide(1.0, 0.0)
    assert (room.observation(scan=False)["ranges"] == before).all()  # the last ring
    after = room.observation()["ranges"]  # cast again by default
    assert after[0] / room.unit == pytest.approx(2.0 - 1.5, abs=1e-5)


def test_a_glide_shorter_than_a_substep_is_one_substep(room):
    # 0.007 from touching the wall's face (x = 2 - r): a 0.01 glide is one substep, not taken
    room.reset(options={"start": (0.5, 1.0)})
    room._x = 2.0 - 0.25 - 0.007
    assert room.glide(0.01, 0.0) is True and room.pos[0] == 2.0 - 0.25 - 0.007


def test_canvas_edges_and_scale():
    cv = raster.Canvas(0.0, 0.0, 10.0, 5.0, 2.0)
    cv.rect(0.0, 4.0, 1.0, 5.0, raster.WALL)  # the top-left corner: column 0, row 0
    assert (cv.img[0:2, 0:2] == raster.WALL).all() and (cv.img == raster.WALL).all(
        axis=2
    ).sum() == 4
    cv.polygon([(0.0, 5.0), (2.0, 5.0), (0.0, 3.0)], raster.PEG)  # in the corner too
    assert (cv.img[0, 0] == raster.PEG).all()
    cv = raster.Canvas(0.0, 0.0, 10.0, 10.0, 2.0)
    cv.disk(5.0, 5.0, 2.0, raster.ROBOT)  # 2 units at 2 px per unit: 4 px
    got = (cv.img == raster.ROBOT).all(axis=2)
    want = np.array([[(c + 0.5 - 10) ** 2 + (r + 0.5 - 10) ** 2 <= 16 for c in range(20)]
                     for r in range(20)])  # fmt: skip
    assert (got == want).all()
    cv.disk(0.0, 10.0, 1.0, raster.GOAL)  # at the corner: a quarter disc from pixel (0, 0)
    assert (cv.img[0, 0] == raster.GOAL).all()


def surface_y(x: float, hl: float, hr: float, d: float = 8.0, c: float = 1.0) -> float:
    """The height of the first solid thing below (x, +5): the surface, a chamfer, the hole's
    bottom (its bottom block spans the hole's width), from the peg world's documented shape."""
    if hl < x < hr:
        return -d
    if hl - c < x <= hl:
        return -(x - (hl - c))  # the left chamfer falls 1 per unit towards the hole
    if hr <= x < hr + c:
        return -((hr + c) - x)
    return 0.0


MARGIN = 2e-3  # the convex hulls' collision margin: a ray meets a surface 0.001 before it


def test_the_surface_hole_and_chamfers_are_where_their_numbers_put_them(peg):
    hl, hr = peg.hole
    xs = [0.5, 10.0, 28.95, 29.4, 29.85, 30.5, 32.0, 33.5, 34.15, 34.6, 35.05, 50.0, 63.5]
    froms = [[x, 5.0, 0.0] for x in xs]
    tos = [[x, -12.0, 0.0] for x in xs]
    hits = pb.rayTestBatch(froms, tos, physicsClientId=peg._cid)
    bodies = set(peg.blocks)
    for x, h in zip(xs, hits):
        assert h[0] in bodies, x
        assert h[3][1] == pytest.approx(surface_y(x, hl, hr), abs=MARGIN), x
    # from below, up: the blocks' undersides are at -d everywhere beside the hole, -d - 1 under it
    ups = pb.rayTestBatch([[x, -12.0, 0.0] for x in xs], [[x, 5.0, 0.0] for x in xs],
                          physicsClientId=peg._cid)  # fmt: skip
    for x, h in zip(xs, ups):
        assert h[3][1] == pytest.approx(-9.0 if hl < x < hr else -8.0, abs=MARGIN), x
    # across the hole at half depth: its walls at hl and hr, and the workspace's ends at 0 and W
    side = pb.rayTestBatch([[32.0, -4.0, 0.0]] * 2 + [[-2.0, -4.0, 0.0], [66.0, -4.0, 0.0]],
                           [[20.0, -4.0, 0.0], [44.0, -4.0, 0.0], [5.0, -4.0, 0.0],
                            [60.0, -4.0, 0.0]], physicsClientId=peg._cid)  # fmt: skip
    assert [h[3][0] for h in side] == pytest.approx([hl, hr, 0.0, 64.0], abs=MARGIN)


def test_in_the_hole_the_peg_stops_at_its_walls_upright(peg):
    peg.reset(options={"start": (32.0, 0.5)})
    for a in [6] * 6 + [4] * 5:  # down into the hole, then left against its wall
        peg.step(a)
    assert peg.tip[0] == pytest.approx(peg.hole[0] + 2.0, abs=0.01)  # the peg's half width
    for _ in range(8):
        peg.step(0)
    assert peg.tip[0] == pytest.approx(peg.hole[1] - 2.0, abs=0.01)
    _, orientation = pb.getBasePositionAndOrientation(peg.peg, physicsClientId=peg._cid)
    assert orientation == pytest.approx((0.0, 0.0, 0.0, 1.0), abs=1e-9)  # held upright


def test_sliding_friction_is_the_configured_coefficient():
    """Coulomb: sliding, |Ft| = mu N with mu the setting (it was mu squared: PyBullet
    multiplies the two bodies' coefficients)."""
    w = PegInHoleWorld(**PEG, friction=0.3)
    w.reset(options={"start": (10.0, 0.5)})
    for a in (6, 6, 7, 7):
        obs, *_ = w.step(a)
    fx, fy, _ = obs["wrench"]
    w.close()
    assert -fx == pytest.approx(0.3 * fy, rel=0.02)


def test_more_friction_holds_back_more():
    out = []
    for mu in (0.1, 0.3):
        w = PegInHoleWorld(**PEG, friction=mu)
        w.reset(options={"start": (10.0, 0.5)})
        for a in (6, 6, 7, 7):
            obs, *_ = w.step(a)
        out.append(-obs["wrench"][0] / obs["wrench"][1])
        w.close()
    assert 0.0 < out[0] < out[1]


def test_a_fresh_peg_world_and_its_checks():
    w = PegInHoleWorld(**PEG, step=0.5, hole_x=20.0)
    # before any reset the peg waits above the hole, touching nothing
    obs = w.observation()
    assert w.tip.tolist() == [20.0, 10.0] and obs["wrench"].tolist() == [0.0, 0.0, 0.0]
    assert not w.touching and obs["depth"].tolist() == [0.0]
    pos, _ = pb.getBasePositionAndOrientation(w.peg, physicsClientId=w._cid)
    assert pos == pytest.approx((20.0, 10.0, 0.0))
    assert len(w.dirs) == 8 and w._moves[2] == pytest.approx((0.0, 0.5))  # half-unit moves
    assert w._moves[0] == pytest.approx((0.5, 0.0))
    L = w.unit
    assert w.observation_space["depth"].shape == (1,)
    assert w.observation_space["wrench"].high.tolist() == pytest.approx(
        [2000.0, 2000.0, 2000.0 * 8 * L]
    )
    w.reset(options={"start": (10.0, 10.0)})
    assert w.step(6)[4]["position"] == pytest.approx((10.0, 9.5), abs=1e-9)
    with pytest.raises(ValueError) as e:
        w.step(8)
    assert str(e.value) == "action 8 out of range [0, 8)"
    assert PegInHoleWorld(render_mode="rgb_array").render_mode == "rgb_array"
    w.close()


def test_the_peg_picture_draws_the_solid_where_the_geometry_is(peg):
    """Every pixel well inside or outside the solid (the surface, chamfers, hole bottom, from
    ``surface_y``) has the wall's colour exactly when it is solid; the peg away from it."""
    peg.reset(options={"start": (50.0, 15.0)})  # far from the hole: not in the way
    img = peg.render()
    box, ppu = (-1.0, -10.0, 65.0, 31.0), 8
    hl, hr = peg.hole
    rng = np.random.default_rng(0)
    for x, y in rng.uniform((0.1, -10.0), (63.9, 2.0), size=(1500, 2)):
        top = surface_y(x, hl, hr)
        bottom = -9.0 if hl < x < hr else -8.0
        if min(abs(y - top), abs(y - bottom), abs(x - hl), abs(x - hr)) < 0.3:
            continue  # within two pixels of an edge
        solid = bottom < y < top
        assert (colour(img, box, ppu, x, y) == raster.WALL) == solid, (x, y)
    # the peg: 4 wide, 8 long, its tip at (50, 15); the tip's disc has radius 0.4
    for x, y, inside in [(48.2, 20.0, True), (51.8, 20.0, True), (47.7, 20.0, False),
                         (52.3, 20.0, False), (50.0, 22.8, True), (50.0, 23.3, False),
                         (49.0, 15.3, True), (50.0, 14.6, False)]:  # fmt: skip
        assert (colour(img, box, ppu, x, y) == raster.PEG) == inside, (x, y)
    assert colour(img, box, ppu, 50.0, 15.2) == raster.ROBOT
    assert colour(img, box, ppu, 50.0 - 0.8, 15.1) != raster.ROBOT  # beyond the disc


def test_the_force_arrow_leans_with_the_force():
    peg = PegInHoleWorld(**PEG, friction=0.6)  # friction enough to see the lean
    peg.reset(options={"start": (10.0, 0.5)})
    for a in (6, 6, 7, 7):  # sliding right: friction pushes the peg left, the surface up
        peg.step(a)
    fx, fy, _ = peg.wrench
    img = peg.render()
    box, ppu = (-1.0, -10.0, 65.0, 31.0), 8
    x, y = peg.tip
    f = math.hypot(fx, fy)
    k = 3.0 * math.log1p(f) / f
    ex, ey = x + fx * k, y + fy * k  # the arrow's end, as documented: log-scaled length
    assert ex < x - 0.3  # it leans left
    assert colour(img, box, ppu, x + 0.95 * (ex - x), y + 0.95 * (ey - y)) == raster.FORCE
    assert colour(img, box, ppu, x + 1.3 * (ex - x), y + 1.3 * (ey - y)) != raster.FORCE
    peg.close()


def test_a_new_trial_carries_no_contact_from_the_last(peg):
    """A trial that ends pressed against the hole's wall: the next one, placed on the open
    surface, is pushed by nothing but its own moves (PyBullet keeps a teleported body's contact
    manifolds unless they are dropped)."""
    peg.reset(options={"start": (32.0, 0.5)})
    for a in [6] * 12 + [4] * 3:  # down into the hole, then pressed against its left wall
        peg.step(a)
    assert peg.touching
    obs, info = peg.reset(options={"start": (10.0, 0.5)})
    assert obs["wrench"].tolist() == [0.0, 0.0, 0.0]
    for _ in range(3):
        obs, *_ = peg.step(6)  # straight down, onto the surface and into it
    assert peg.tip[0] == pytest.approx(10.0, abs=1e-6)  # not pushed sideways
    fx, fy, mz = obs["wrench"]
    assert fy == pytest.approx(20.0, rel=1e-3) and abs(fx) < 1e-6 and abs(mz) < 1e-6


def test_two_peg_worlds_each_read_their_own_peg():
    a = PegInHoleWorld(**PEG)
    b = PegInHoleWorld(**PEG)
    a.reset(options={"start": (10.0, 10.0)})
    b.reset(options={"start": (40.0, 0.5)})
    b.step(6)
    b.step(6)  # b presses on its surface; a floats
    a.step(6)
    assert a.tip == pytest.approx([10.0, 9.0]) and not a.touching
    assert b.tip[0] == pytest.approx(40.0) and b.touching and b.wrench[1] > 0.0
    a.close()
    b.close()


def test_contact_forces_sum_over_contacts_and_a_light_touch_counts(peg):
    peg.reset(options={"start": (32.0, 0.5)})
    for a in [6] * 12 + [4] * 3:  # at the hole's bottom, against its left wall
        peg.step(a)
    obs, *_ = peg.step(5)  # down and left: the bottom pushes up, the wall pushes right
    fx, fy, _ = obs["wrench"]
    # each contact stops its share of the blocked push: sin 45 of max_force each
    assert fx == pytest.approx(20.0 / math.sqrt(2), rel=1e-3)
    assert fy == pytest.approx(20.0 / math.sqrt(2), rel=1e-3)
    # in SI and internal units the wrench points the same way (units scale it, nothing else)
    w = peg.wrench
    assert obs["wrench"][0] / obs["wrench"][1] == pytest.approx(w[0] / w[1])
    peg.reset(options={"start": (10.0, 0.5)})
    peg.step(6)
    peg.step(6)
    peg.push(0.0, -1e-5)  # the lightest push: a hundred-thousandth of a step
    assert peg.touching and peg.observation()["wrench"][1] == pytest.approx(20.0 * 1e-5, rel=1e-2)
    peg.reset(options={"start": (32.0, 0.5)})
    peg.push(0.0, 0.0)  # above the hole: no depth
    assert peg.depth() == 0.0


def test_the_peg_occupancy_includes_the_solids_boundary():
    w = PegInHoleWorld(**PEG, hole_depth=6.0, clearance=0.0, hole_x=31.0)  # hole [29, 33]
    occ, x0, y0, res = w.occupancy(2.0)  # cell centres on odd x, even y from -6
    assert (x0, y0) == (0.0, -7.0)
    at = lambda x, y: occ[round((y - y0) / res - 0.5), round((x - x0) / res - 0.5)]  # noqa: E731
    assert at(27.0, 0.0) and at(27.0, -6.0)  # the surface's top, the block's bottom
    assert at(29.0, -2.0) and at(33.0, -2.0)  # the hole's walls, on their faces
    assert not at(31.0, -2.0)  # the hole
    assert at(31.0, -6.0)  # the hole's bottom, its top face
    assert not at(29.0, 0.0)  # the chamfer opens the mouth: x <= hl - 1 at the surface
    assert not at(27.0, 2.0)  # above the surface
    w.close()


def test_a_peg_step_counts_and_truncates_and_names_a_bad_start():
    w = PegInHoleWorld(**PEG, max_steps=3)
    w.reset(options={"start": (10.0, 10.0)})
    out = [w.step(6) for _ in range(3)]
    assert [o[4]["steps"] for o in out] == [1, 2, 3]
    assert [o[3] for o in out] == [False, False, True]  # truncated at max_steps exactly
    assert all(o[1] == 0.0 and o[2] is False for o in out)  # no reward, never terminated here
    w.close()
    with pytest.raises(ValueError) as e:
        PegInHoleWorld(**PEG, peg_start=[1.0, 2.0, 3.0])
    assert str(e.value) == "peg_start must hold groups of 4 numbers (x0, y0, x1, y1), got 3"
    assert PegInHoleWorld(**PEG).occupancy()[3] == 0.5  # the default resolution


def test_a_start_region_option_is_named_when_malformed(room):
    with pytest.raises(ValueError) as e:
        room.reset(options={"start_region": (1.0, 2.0)})
    assert str(e.value) == "start_region must hold groups of 4 numbers (x0, y0, x1, y1), got 2"
