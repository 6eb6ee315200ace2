"""The user's own room (issue 44): map_server maps and OccupancyGrids read as Nav2 reads them,
a map as the world, bad maps refused by name, and the paper's mazes as map files giving the
built-in worlds' numbers. Expected cells come from map_io's formulas written out here, pixel
by pixel, not from the reader under test."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from sim_bridge.params import WorldParams
from sim_bridge.worlds import MapWorld, make_world
from tdavq_ros.training.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyMap,
    from_grid,
    load_map,
    save_map,
)

ROOT = Path(__file__).resolve().parents[1]


def write_map(tmp: Path, pixels: np.ndarray, img_mode: str = "L", **meta) -> Path:
    """An image (top row first, as a picture) and its map_server YAML."""
    Image.fromarray(pixels, img_mode).save(tmp / "m.png")
    y = {"image": "m.png", "resolution": 0.1, "origin": [1.0, -2.0, 0.0], "negate": 0,
         "occupied_thresh": 0.65, "free_thresh": 0.196, **meta}  # fmt: skip
    (tmp / "m.yaml").write_text(yaml.safe_dump(y))
    return tmp / "m.yaml"


def map_io(shade: float, negate: bool, occ_t: float, free_t: float) -> int:
    """nav2 map_io's trinary rule for one pixel's shade in [0, 1]."""
    occ = shade if negate else 1.0 - shade
    return OCCUPIED if occ > occ_t else FREE if occ < free_t else UNKNOWN


@pytest.mark.parametrize("negate", [0, 1])
def test_a_grey_map_is_read_pixel_by_pixel_as_map_io_reads_it(tmp_path, negate):
    """Every grey level 0..255 in one image: each cell as map_io's rule gives it, the image's
    top row the map's top (row 0 of the grid is the bottom), origin and resolution kept."""
    px = np.arange(256, dtype=np.uint8).reshape(16, 16)
    m = load_map(write_map(tmp_path, px, negate=negate))
    want = np.array([[map_io(v / 255.0, bool(negate), 0.65, 0.196) for v in row] for row in px])
    assert np.array_equal(m.data, want[::-1])
    assert m.resolution == 0.1 and m.origin == (1.0, -2.0)
    assert m.bounds == pytest.approx((1.0, -2.0, 2.6, -0.4))
    assert m.cell(1.05, -1.95) == (0, 0) and m.cell(2.55, -0.45) == (15, 15)


def test_colour_and_alpha_are_averaged_in_as_map_io_does(tmp_path):
    """RGBA: the shade is the mean of R, G, B and (trinary) the opacity; a transparent white
    pixel is a mean of 0.75 (unknown), an opaque one 1.0 (free)."""
    px = np.zeros((2, 3, 4), dtype=np.uint8)
    px[..., 3] = 255
    px[0, 0] = (255, 255, 255, 0)  # transparent white: (1 + 1 + 1 + 0) / 4 = 0.75
    px[0, 1] = (255, 255, 255, 255)
    px[0, 2] = (255, 0, 0, 255)  # red: 0.5
    px[1, 0] = (0, 0, 0, 255)
    px[1, 1] = (200, 100, 50, 255)
    px[1, 2] = (255, 255, 0, 128)
    m = load_map(write_map(tmp_path, px, img_mode="RGBA"))
    for r, c in np.ndindex(2, 3):
        p = px[r, c].astype(float) / 255.0
        assert m.data[1 - r, c] == map_io(p.mean(), False, 0.65, 0.196), (r, c)


def test_scale_and_raw_modes(tmp_path):
    """scale: a pixel not fully opaque is unknown, the rest thresholded; raw: the value itself
    (0 free, 100 occupied, anything else unknown here)."""
    px = np.array([[255, 0, 120]], dtype=np.uint8)
    la = np.stack([px, np.array([[255, 255, 254]], dtype=np.uint8)], axis=-1)
    m = load_map(write_map(tmp_path, la, img_mode="LA", mode="scale"))
    assert m.data.tolist() == [[FREE, OCCUPIED, UNKNOWN]]
    raw = np.array([[0, 100, 50, 255]], dtype=np.uint8)
    m = load_map(write_map(tmp_path, raw, mode="raw"))
    assert m.data.tolist() == [[FREE, OCCUPIED, UNKNOWN, UNKNOWN]]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"image": "gone.pgm"}, "its image"),
        ({"resolution": 0.0}, "resolution must be > 0"),
        ({"resolution": -0.05}, "resolution must be > 0"),
        ({"free_thresh": 0.7}, "thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1"),
        ({"occupied_thresh": 1.5}, "thresholds must satisfy"),
        ({"origin": [0.0, 0.0]}, "origin must be [x, y, yaw]"),
        ({"origin": [0.0, 0.0, 0.3]}, "origin yaw 0.3 is not supported"),
        ({"mode": "fancy"}, "mode 'fancy' is none of trinary, scale, raw"),
    ],
)
def test_a_bad_map_file_is_refused_naming_the_problem(tmp_path, change, message):
    path = write_map(tmp_path, np.full((4, 4), 254, dtype=np.uint8), **change)
    with pytest.raises(ValueError, match=r"map .*m\.yaml") as e:
        load_map(path)
    assert message in str(e.value)
    (tmp_path / "bad.yaml").write_text("resolution: 0.1\n")
    with pytest.raises(ValueError, match="no 'image'"):
        load_map(tmp_path / "bad.yaml")
    with pytest.raises(ValueError, match="cannot be read"):
        load_map(tmp_path / "none.yaml")


def test_walls_become_few_boxes_that_cover_them_exactly():
    """Random walls (unknown cells included): the boxes' union is exactly the wall cells, no
    two boxes overlap, and there are at most as many as the rows' runs."""
    rng = np.random.default_rng(3)
    data = rng.choice([FREE, OCCUPIED, UNKNOWN], size=(30, 40), p=[0.6, 0.3, 0.1]).astype(np.int8)
    m = OccupancyMap(data, 0.05, (-1.0, 2.0))
    for unknown in (True, False):
        cover = np.zeros(data.shape, dtype=int)
        boxes = m.boxes(unknown)
        for x0, y0, x1, y1 in boxes:
            c0, r0 = round((x0 + 1.0) / 0.05), round((y0 - 2.0) / 0.05)
            c1, r1 = round((x1 + 1.0) / 0.05), round((y1 - 2.0) / 0.05)
            cover[r0:r1, c0:c1] += 1
        walls = (data == OCCUPIED) | ((data == UNKNOWN) if unknown else False)
        assert np.array_equal(cover, walls.astype(int))
        runs = sum(len([1 for k in range(40) if walls[r, k] and (k == 0 or not walls[r, k - 1])])
                   for r in range(30))  # fmt: skip
        assert len(boxes) <= runs


def test_clearance_is_the_distance_from_each_cell_centre_to_the_nearest_wall_cell():
    """Against a brute force: a cell is clear when every wall cell's nearest point (and the map's
    edge, beyond which lies wall) is farther than the radius from its centre."""
    rng = np.random.default_rng(5)
    data = np.where(rng.random((20, 25)) < 0.15, OCCUPIED, FREE).astype(np.int8)
    m = OccupancyMap(data, 0.1, (0.0, 0.0))
    clear = m.clearance(0.17)
    walls = np.argwhere(data == OCCUPIED)
    for (r, c), ok in np.ndenumerate(clear):
        cx, cy = (c + 0.5) * 0.1, (r + 0.5) * 0.1
        edge = min(cx, cy, 2.5 - cx, 2.0 - cy)
        d = min((math.hypot(max(abs(cx - (wc + 0.5) * 0.1) - 0.05, 0.0),
                            max(abs(cy - (wr + 0.5) * 0.1) - 0.05, 0.0))
                 for wr, wc in walls), default=math.inf)  # fmt: skip
        assert ok == (d > 0.17 and edge > 0.17), (r, c)


def test_a_saved_map_reads_back_the_same_and_an_occupancy_grid_is_read_as_map_saver_writes():
    """save_map writes what map_saver writes (254 free, 0 occupied, 205 unknown, a YAML with
    free_thresh 0.196 so 205 stays unknown); from_grid reads OccupancyGrid values (-1 unknown,
    0..25 free, 65..100 occupied, between unknown)."""
    import tempfile

    data = np.array([[FREE, OCCUPIED, UNKNOWN], [OCCUPIED, FREE, FREE]], dtype=np.int8)
    m = OccupancyMap(data, 0.05, (-3.0, 4.5))
    with tempfile.TemporaryDirectory() as d:
        y = save_map(m, Path(d) / "room")
        back = load_map(y)
        px = np.asarray(Image.open(Path(d) / "room.pgm"))
    assert np.array_equal(back.data, data) and back.origin == (-3.0, 4.5)
    assert px.tolist() == [[0, 254, 254], [254, 0, 205]]  # top row first
    g = from_grid([-1, 0, 25, 26, 64, 65, 100, 120], 4, 2, 0.1, (1.0, 2.0), "test")
    assert g.data.tolist() == [[UNKNOWN, FREE, FREE, UNKNOWN], [UNKNOWN, OCCUPIED, OCCUPIED,
                                                              UNKNOWN]]  # fmt: skip
    with pytest.raises(ValueError, match="resolution must be > 0"):
        from_grid([0], 1, 1, 0.0, (0.0, 0.0))
    with pytest.raises(ValueError, match="3 cells for 2 x 2"):
        from_grid([0, 0, 0], 2, 2, 0.1, (0.0, 0.0))


def test_a_map_is_read_from_a_bag_the_last_occupancy_grid(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from tdavq_ros.bags.maps import map_from_bag

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    stamp = T["builtin_interfaces/msg/Time"](sec=1, nanosec=0)

    def grid(vals, ox):
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=stamp, resolution=0.5, width=2, height=2,
            origin=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=ox, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        )  # fmt: skip
        return T["nav_msgs/msg/OccupancyGrid"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"), info=info,
            data=np.array(vals, dtype=np.int8))  # fmt: skip

    bag = tmp_path / "slam"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/map", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        for k, (vals, ox) in enumerate((([0, 0, 0, 0], 0.0), ([100, 0, -1, 0], 2.0))):
            w.write(c, 10 + k, ts.serialize_cdr(grid(vals, ox), "nav_msgs/msg/OccupancyGrid"))
    m = map_from_bag(bag)
    assert m.data.tolist() == [[OCCUPIED, FREE], [UNKNOWN, FREE]] and m.origin == (2.0, 0.0)
    with pytest.raises(ValueError, match="no OccupancyGrid on /other"):
        map_from_bag(bag, "/other")
    with pytest.raises(ValueError, match="not a rosbag2 bag"):
        map_from_bag(tmp_path)


# -- a map as the world -------------------------------------------------------------------------


def map_world(tmp_path, data: np.ndarray, res: float = 0.05, **params) -> MapWorld:
    save_map(OccupancyMap(data, res, (0.0, 0.0)), tmp_path / "room")
    p = {"world": "map", "map": str(tmp_path / "room.yaml"), "unit": 1.0, "step": 0.5,
         "robot_radius": 0.125, "goal": [2.0, 0.0, 3.0, 2.0], "start": [0.0, 0.0, 1.0, 2.0],
         **params}  # fmt: skip
    return make_world(WorldParams.from_dict(p))


def two_rooms(door: bool = True) -> np.ndarray:
    """3 m x 2 m at 0.05 m: a wall at x = 1.5 m, a door 1 m wide in it (y 0.5 to 1.5)."""
    d = np.full((40, 60), FREE, dtype=np.int8)
    d[:, 29:31] = OCCUPIED
    if door:
        d[10:30, 29:31] = FREE
    return d


def test_a_map_world_moves_on_its_lattice_and_its_walls_stop_moves(tmp_path):
    w = map_world(tmp_path, two_rooms())
    assert w.bounds == pytest.approx((0.0, 0.0, 3.0, 2.0))
    assert sorted(w.starts) == [(x, y) for x in (0.25, 0.75) for y in (0.25, 0.75, 1.25, 1.75)]
    assert w.blocked(1.25, 0.25, 0.5, 0.0)  # the wall below the door
    assert not w.blocked(1.25, 0.75, 0.5, 0.0)  # through the door
    assert w.shortest_path((0.25, 0.25)) == 5  # up one, east four (x 2.25 is in the goal)
    occ, x0, y0, res = w.occupancy()
    assert occ.shape == (40, 60) and (x0, y0, res) == (0.0, 0.0, 0.05)
    w.close()


@pytest.mark.parametrize(
    "data, params, message",
    [
        (two_rooms(door=False), {}, "no free path from any start to the goal"),
        (two_rooms(), {"goal": [1.45, 0.0, 1.55, 2.0]}, "the goal region .* has no free lattice"),
        (two_rooms(), {"start": [1.45, 0.0, 1.55, 2.0]}, "no free position"),
        (two_rooms(), {"goal": [5.0, 0.0, 6.0, 2.0]}, "the goal region .* lies outside the map"),
        (two_rooms(), {"unit": 0.5}, "world: map needs map: .* and unit: 1.0"),
    ],
)
def test_a_map_that_cannot_be_a_task_is_refused_naming_why(tmp_path, data, params, message):
    with pytest.raises(ValueError, match=message):
        map_world(tmp_path, data, **params)


def test_unknown_cells_are_walls_by_default_and_free_when_asked(tmp_path):
    d = two_rooms()
    d[:, 50:] = UNKNOWN  # the goal room's east part (x >= 2.5 m) unknown
    w = map_world(tmp_path, d)
    assert not w.is_free(2.75, 1.25) and w.is_free(2.25, 1.25)
    w.close()
    w = map_world(tmp_path, d, map_unknown="free")
    assert w.is_free(2.75, 1.25)
    w.close()


def test_the_office_example_is_what_its_script_draws():
    import runpy

    office = runpy.run_path(str(ROOT / "docs" / "draw_office.py"))["office"]()
    m = load_map(ROOT / "config" / "maps" / "office.yaml")
    assert np.array_equal(m.data, office.data) and m.resolution == 0.05


# -- the paper's mazes as map files: the built-in worlds' numbers (a round trip) ---------------


def maze_as_map(task: str, tmp: Path) -> Path:
    """The built-in maze drawn as a map_server map at 0.05 m a pixel (its walls as they are,
    rasterised here), and a task file over it: units in metres (unit 1.0, step 0.5 m, the
    goal, start and radius in metres, delta halved with the scale so every distance the
    quantizer compares is the maze's times 0.5, exactly)."""
    from tdavq_ros.training import run_config

    cfg = run_config.load(task)
    sim = yaml.safe_load(cfg.path.read_text())
    world = make_world(WorldParams.from_file(cfg.path))
    L, res = world.unit, 0.05
    W, H = world.width * L, world.height * L
    data = np.full((round(H / res), round(W / res)), FREE, dtype=np.int8)
    for x0, y0, x1, y1 in world.walls:  # cell centres inside a wall are wall (metres)
        cx = (np.arange(data.shape[1]) + 0.5) * res
        cy = (np.arange(data.shape[0]) + 0.5) * res
        inx = (cx >= x0 * L) & (cx <= x1 * L)
        iny = (cy >= y0 * L) & (cy <= y1 * L)
        data[np.ix_(iny, inx)] = OCCUPIED
    world.close()
    save_map(OccupancyMap(data, res, (0.0, 0.0)), tmp / "maze")
    s = sim["tdavq_sim"]["ros__parameters"]
    p = sim["tdavq_planner"]["ros__parameters"]
    half = lambda v: [x * L for x in v]  # noqa: E731 (units -> metres)
    s2 = {"world": "map", "map": "maze.yaml", "unit": 1.0, "step": s["step"] * L,
          "goal": half(s["goal"]), "start": half(s["start"]), "robot_radius":
          s["robot_radius"] * L, "n_beams": s["n_beams"], "beam_range": s["beam_range"] * L,
          "max_steps": s["max_steps"]}  # fmt: skip
    t = dict(p["task"])
    t.update(unit=1.0, step=t["step"] * L, goal=half(t["goal"]))
    t.pop("workspace", None)
    t["map"] = "maze.yaml"
    learner = dict(p["learner"], delta=p["learner"]["delta"] * L)
    planner = {"task": t, "learner": learner, "run": p["run"]}
    out = tmp / "maze_task.yaml"
    out.write_text(yaml.safe_dump({"tdavq_sim": {"ros__parameters": s2},
                                   "tdavq_planner": {"ros__parameters": planner}}))  # fmt: skip
    return out


@pytest.mark.parametrize("task, trials", [("open_maze", 300), ("critical_maze", 200)])
def test_the_papers_mazes_as_map_files_learn_exactly_as_the_built_in_worlds(tmp_path, task,
                                                                            trials):  # fmt: skip
    """The open maze (Fig. 5) and the critical-region maze (Fig. 6) as map files: the same
    starts, the same steps and returns in every trial, the same codebook (in metres) and Q."""
    from tdavq_ros.training import run_config
    from tdavq_ros.training.runner import train

    runs = {}
    for name, path in (("built-in", task), ("map", maze_as_map(task, tmp_path))):
        cfg = run_config.load(path)
        agent, res = train(cfg, seed=3, out=tmp_path / name, trials=trials, progress=False)
        runs[name] = ([(r.steps, r.ret, r.success) for r in res], agent)
    (a, agent_a), (b, agent_b) = runs["built-in"], runs["map"]
    assert a == b
    assert np.array_equal(agent_a.codewords, agent_b.codewords)
    assert np.array_equal(agent_a.q, agent_b.q)


def test_where_a_round_robot_fits_is_judged_against_the_wall_squares_exactly(tmp_path):
    """The wall x in [1.45, 1.55] m: a robot of radius 0.125 m fits 0.13 m from its face and
    not 0.12 m from it, wherever in its cell the point lies (a raster of clearances at cell
    centres would call 0.13 m off a wall from a centre 0.125 m off: a realistic base then
    touched walls in free space)."""
    w = map_world(tmp_path, two_rooms())
    for y in (0.3, 0.31, 0.34):  # below the door, anywhere in a cell
        assert w.is_free(1.45 - 0.13, y) and not w.is_free(1.45 - 0.12, y)
        assert w.is_free(1.55 + 0.13, y) and not w.is_free(1.55 + 0.12, y)
    assert w.is_free(1.5, 1.0)  # in the door
    assert not w.is_free(0.1, 1.0) and w.is_free(0.13, 1.0)  # the map's edge is a wall
    w.close()
