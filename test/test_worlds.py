"""The PyBullet worlds: motion, sensing, contact forces, insertion, truncation, determinism."""

from pathlib import Path

import numpy as np
import pytest

from sim_bridge.params import WorldParams
from sim_bridge.raster import save_png
from sim_bridge.worlds import MazeWorld, PegInHoleWorld, make_world

CONFIG = Path(__file__).resolve().parents[1] / "config"
N, E, S, W = range(4)
RIGHT, UP, LEFT, DOWN, DOWN_RIGHT = 0, 2, 4, 6, 7


def world(name, **kw):
    p = WorldParams.from_file(CONFIG / f"{name}.yaml")
    return make_world(WorldParams.from_dict({**p.to_dict(), **kw}))


@pytest.fixture
def open_maze():
    w = world("open_maze")
    yield w
    w.close()


@pytest.fixture
def critical():
    w = world("critical_maze")
    yield w
    w.close()


def test_walls_block_and_bump_is_reported(open_maze):
    w = open_maze
    w.reset(options={"start": (3.5, 2.5)})  # wall A spans x 4..5, y 0..6
    obs, r, term, trunc, info = w.step(E)
    assert info["bump"] and np.allclose(info["position"], [3.5, 2.5])
    assert np.allclose(obs["pose"], [3.5 * 0.5, 2.5 * 0.5])  # SI: 0.5 m per unit
    obs, r, term, trunc, info = w.step(W)
    assert not info["bump"] and np.allclose(info["position"], [2.5, 2.5])
    assert (r, term) == (0.0, False)  # worlds give no reward and never terminate
    w.reset(options={"start": (0.5, 0.5)})
    assert w.step(S)[4]["bump"] and w.step(W)[4]["bump"]  # outer walls


def test_the_pose_is_reported_in_metres_on_both_axes(open_maze):
    """Positions live in world units, the observation in metres: x and y each times the unit
    (0.5 m in the task file), from reset, from a step and from pose_of alike."""
    w = open_maze
    assert w.unit == 0.5
    obs, _ = w.reset(options={"start": (0.5, 2.5)})
    np.testing.assert_array_equal(obs["pose"], [0.25, 1.25])
    np.testing.assert_array_equal(w.pose_of(3.5, 1.5), [1.75, 0.75])
    x, y, bumped = w.move(0.5, 2.5, 0)  # North, as step takes it
    obs = w.step(0)[0]
    np.testing.assert_array_equal(obs["pose"], [x * 0.5, y * 0.5])
    assert (x, y, bumped) == (0.5, 3.5, False)
    # move changes nothing: West from (3.5, 2.5) goes on, East stops at wall A (x 4..5)
    assert w.move(3.5, 2.5, W) == (2.5, 2.5, False)
    assert w.move(3.5, 2.5, E) == (3.5, 2.5, True)
    np.testing.assert_array_equal(w.pos, [0.5, 3.5])


def test_barrier_blocks_and_opening_is_passable(critical):
    w = critical
    w.reset(options={"start": (20.5, 13.5)})  # just below the barrier (y 14..15)
    assert w.step(N)[4]["bump"]
    w.reset(options={"start": (40.5, 13.5)})  # below the opening x 40..41
    for _ in range(2):
        assert not w.step(N)[4]["bump"]
    assert np.allclose(w.pos, [40.5, 15.5])
    # the sides of the opening are walls
    w.reset(options={"start": (40.5, 14.5)})
    assert w.step(E)[4]["bump"] and w.step(W)[4]["bump"]


def test_shortest_path_about_sixty_and_grid_about_1500(critical):
    assert 55 <= critical.shortest_path() <= 65
    assert critical.width * critical.height == 1500


def test_goal_line_reported(critical):
    w = critical
    w.reset(options={"start": (5.5, 28.5)})
    assert not w._info(False)["goal"]
    assert w.step(N)[4]["goal"]


def test_range_beams_match_hand_computed_distances(open_maze):
    w = open_maze
    obs, _ = w.reset(options={"start": (2.5, 3.5)})
    # beam 0 points east (+x), beam 4 north, beam 8 west, beam 12 south; 16 beams over 360 deg
    r = obs["ranges"] / 0.5
    assert r[0] == pytest.approx(4.0 - 2.5, abs=1e-6)  # wall A at x = 4
    assert r[4] == pytest.approx(10.0 - 3.5, abs=1e-6)  # top wall at y = 10
    assert r[8] == pytest.approx(2.5, abs=1e-6)  # left wall at x = 0
    assert r[12] == pytest.approx(3.5, abs=1e-6)  # bottom wall at y = 0
    # beam 2 (45 deg): hits wall A's face x = 4 after 1.5 in x -> 1.5 * sqrt(2)
    assert r[2] == pytest.approx(1.5 * np.sqrt(2), abs=1e-6)
    assert len(r) == 16 and np.all(r <= 10.0)


def test_truncates_at_step_limit():
    w = world("open_maze", max_steps=5)
    w.reset(seed=0)
    truncs = [w.step(N)[3] for _ in range(5)]
    assert truncs == [False] * 4 + [True]
    w.close()


def test_determinism_same_seed_same_observations_bit_for_bit():
    runs = []
    for _ in range(2):
        for name, n_act in (("open_maze", 4), ("peg_in_hole", 8)):
            w = world(name)
            obs, _ = w.reset(seed=42)
            rng = np.random.default_rng(7)
            seq = [np.concatenate([np.ravel(v) for v in obs.values()])]
            for a in rng.integers(0, n_act, 300):
                obs, *_ = w.step(int(a))
                seq.append(np.concatenate([np.ravel(v) for v in obs.values()]))
            runs.append(np.array(seq).tobytes())
            w.close()
    assert runs[0] == runs[2] and runs[1] == runs[3]


def test_action_out_of_range_is_a_clear_error(open_maze):
    open_maze.reset(seed=0)
    with pytest.raises(ValueError, match=r"out of range \[0, 4\)"):
        open_maze.step(4)
    with pytest.raises(ValueError, match="integer"):
        open_maze.step(1.5)


@pytest.mark.parametrize(
    "name, kw, match",
    [
        ("critical_maze", dict(opening=[0.0, 60.0]), "opening"),
        ("critical_maze", dict(opening=[45.0, 44.0]), "opening"),
        ("open_maze", dict(start=[4.2, 1.0, 4.8, 5.0]), "start"),
        ("open_maze", dict(walls=[1.0, 1.0, 0.0, 2.0]), r"walls\[0\]"),
        ("peg_in_hole", dict(peg_size=[5.0, 8.0]), "cannot fit the hole"),
        ("peg_in_hole", dict(peg_start=[2.0, -3.0, 60.0, 10.0]), "peg_start"),
        ("peg_in_hole", dict(insert_depth=9.0), "insert_depth"),
        ("open_maze", dict(unit=-1.0), "unit"),
        ("open_maze", dict(wals=[]), "wals"),
    ],
)
def test_impossible_configuration_refused_naming_the_value(name, kw, match):
    with pytest.raises(ValueError, match=match):
        world(name, **kw)


def test_bad_file_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("tdavq_sim:\n  ros__parameters:\n    unit: fast\n")
    with pytest.raises(ValueError, match="unit must be a finite number"):
        WorldParams.from_file(bad)
    with pytest.raises(FileNotFoundError, match=r"missing\.yaml"):
        WorldParams.from_file(tmp_path / "missing.yaml")


@pytest.fixture
def peg():
    w = world("peg_in_hole")
    yield w
    w.close()


def test_peg_free_space_zero_wrench_and_surface_reaction_sign(peg):
    obs, _ = peg.reset(options={"start": (12.0, 3.0)})
    obs, *_, info = peg.step(DOWN)
    assert not info["contact"] and np.all(obs["wrench"] == 0.0)  # exactly zero in free space
    for _ in range(4):
        obs, *_, info = peg.step(DOWN)
    # pressing down on the surface: the surface pushes the peg up (+y) with the arm's force
    fx, fy, mz = obs["wrench"]
    assert info["contact"] and fy == pytest.approx(20.0, rel=0.02)
    assert abs(fx) < 1e-6 and abs(mz) < 1e-6
    assert obs["pose"][1] == pytest.approx(0.0, abs=0.01 * 0.005)
    # sliding right while pressing: friction on the peg points left (-x), torque about the
    # wrist (8 units above the tip) is then negative (clockwise)
    obs, *_ = peg.step(DOWN_RIGHT)
    fx, fy, mz = obs["wrench"]
    assert fx < 0 and fy > 0 and mz < 0
    assert obs["depth"][0] == 0.0


def test_peg_enters_hole_only_when_aligned(peg):
    # straight down beside the hole: stopped by the surface
    peg.reset(options={"start": (26.0, 2.0)})
    for _ in range(10):
        obs, *_, info = peg.step(DOWN)
    assert not info["inserted"] and info["depth_units"] == 0.0 and info["contact"]
    # straight down above the hole's axis: in it goes
    peg.reset(options={"start": (32.0, 2.0)})
    depths = []
    for _ in range(10):
        obs, *_, info = peg.step(DOWN)
        depths.append(info["depth_units"])
    assert info["inserted"] and depths[-1] >= 4.0 and obs["depth"][0] > 0
    # pushing down the hole wall: a sideways push gives a horizontal reaction
    obs, *_, info = peg.step(RIGHT)
    assert obs["wrench"][0] < 0 and info["contact"]


def test_peg_limits_clip_and_report(peg):
    peg.reset(options={"start": (2.0, 10.0)})
    obs, *_, info = peg.step(LEFT)
    assert info["bump"] and peg.tip[0] == pytest.approx(2.0)


def test_render_saves_png(tmp_path, critical, peg):
    for w in (critical, peg):
        w.reset(seed=3)
        img = w.render()
        assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
        assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 4  # walls, free, robot/peg, ...
        out = tmp_path / f"{type(w).__name__}.png"
        save_png(img, out)
        assert out.stat().st_size > 500


def test_gymnasium_env_checker_passes(open_maze):
    from gymnasium.utils.env_checker import check_env

    w = world("peg_in_hole")
    for env in (MazeWorld(WorldParams.from_file(CONFIG / "open_maze.yaml")), w):
        check_env(env, skip_render_check=True)
        env.close()
    assert isinstance(w, PegInHoleWorld)


def test_occupancy_grids_hold_the_walls_and_the_hole():
    """Cells whose centres lie in a wall are occupied; the opening, the hole and free space
    are not (checked at points derived from the configuration, not from the grid code)."""
    maze = from_param_file_path("critical_maze")
    occ, x0, y0, res = maze.occupancy(0.5)

    def at(x, y):
        return bool(occ[int((y - y0) / res), int((x - x0) / res)])

    assert at(20.2, 14.6) and at(-0.6, 5.2) and at(45.2, 30.6)  # barrier, outer walls
    assert not at(40.6, 14.6)  # the opening (x 40-41)
    assert not at(20.2, 5.2) and not at(20.2, 25.2)
    maze.close()
    peg = from_param_file_path("peg_in_hole")
    occ, x0, y0, res = peg.occupancy(0.5)
    hl, hr = peg.hole
    assert at(5.2, -4.2) and at(60.2, -0.2)  # the surface's blocks
    assert not at(32.2, -4.2) and not at(32.2, 10.2)  # inside the hole, above the surface
    assert not at(hl - 0.6, -0.2)  # the chamfer's mouth is open near the surface
    assert at(32.2, -8.6)  # the hole's bottom
    peg.close()


def from_param_file_path(name):
    from sim_bridge.worlds import from_param_file

    return from_param_file(str(CONFIG / f"{name}.yaml"))
