"""A room as Nav2 knows it: a map_server map (``map.yaml`` over a PGM or PNG) or a
nav_msgs/OccupancyGrid, as an occupancy grid in map metres (ROS-free).

The map_server format (nav2_map_server's ``map_io``, read the same way here):

- ``image``: the picture, relative to the YAML file; ``resolution``: metres per pixel (> 0);
  ``origin``: ``[x, y, yaw]``, the pose of the lower-left pixel's corner (yaw must be 0 here:
  "many parts of the system currently ignore yaw", and so do the lattice moves);
- each pixel's shade in [0, 1] is the mean of its colour channels (and, in ``trinary`` mode,
  its inverted alpha); ``occ = shade`` with ``negate``, else ``1 - shade``;
- ``mode: trinary`` (the default): occupied where ``occ > occupied_thresh``, free where
  ``occ < free_thresh``, unknown between; ``scale``: a transparent pixel is unknown, the rest
  thresholded alike (the values between are partly occupied: counted as unknown here);
  ``raw``: the shade times 255 is the cell's value (0 free, 100 occupied, others unknown).

Images are read with Pillow (the imaging library matplotlib itself needs, so no new install).
Row 0 of a grid here is the map's bottom row (as in OccupancyGrid's ``data``); unknown cells are
walls unless asked otherwise (``walls``). ``boxes`` merges the walls into few rectangles (runs
along each row, then runs of equal runs upwards): what a simulator loads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

FREE, OCCUPIED, UNKNOWN = 0, 100, -1
MODES = ("trinary", "scale", "raw")
Rect = tuple[float, float, float, float]


@dataclass(frozen=True)
class OccupancyMap:
    """Cells ``data[row, col]`` (0 free, 100 occupied, -1 unknown; row 0 at the bottom),
    ``resolution`` metres per cell, the lower-left corner at ``origin`` (x, y) in metres."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float]
    source: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape

    @property
    def bounds(self) -> Rect:
        """The map's extent (x0, y0, x1, y1) in metres."""
        rows, cols = self.data.shape
        x0, y0 = self.origin
        return x0, y0, x0 + cols * self.resolution, y0 + rows * self.resolution

    def walls(self, unknown_is_wall: bool = True) -> np.ndarray:
        """Cells a robot may not enter: occupied ones, and unknown ones unless told not to."""
        w = self.data == OCCUPIED
        return w | (self.data == UNKNOWN) if unknown_is_wall else w

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) a point (m) falls in (it may lie outside the map)."""
        return (math.floor((y - self.origin[1]) / self.resolution),
                math.floor((x - self.origin[0]) / self.resolution))  # fmt: skip

    def boxes(self, unknown_is_wall: bool = True) -> list[Rect]:
        """The walls as few axis-aligned rectangles (m): each row's runs of wall cells, merged
        with the same run in the rows above."""
        w = self.walls(unknown_is_wall)
        rows, cols = w.shape
        open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row
        out: list[tuple[int, int, int, int]] = []
        for r in range(rows + 1):
            runs = set(_runs(w[r])) if r < rows else set()
            for run in list(open_runs):
                if run not in runs:
                    out.append((run[0], open_runs.pop(run), run[1], r))
            for run in runs:
                open_runs.setdefault(run, r)
        x0, y0 = self.origin
        s = self.resolution
        return [(x0 + c0 * s, y0 + r0 * s, x0 + c1 * s, y0 + r1 * s) for c0, r0, c1, r1 in out]

    def clearance(self, radius: float, unknown_is_wall: bool = True) -> np.ndarray:
        """Cells whose centre is farther than ``radius`` (m) from every wall cell (and from the
        map's edge): where a round robot of that radius may stand."""
        w = self.walls(unknown_is_wall)
        rows, cols = w.shape
        k = math.ceil(radius / self.resolution + 0.5)
        pad = np.pad(w, k, constant_values=True)  # beyond the map: wall
        near = np.zeros_like(w)
        s = self.resolution
        for dr in range(-k, k + 1):
            for dc in range(-k, k + 1):
                # the nearest point of a wall cell (dr, dc) cells away from a cell's centre
                gx = max(abs(dc) - 0.5, 0.0) * s
                gy = max(abs(dr) - 0.5, 0.0) * s
                if gx * gx + gy * gy <= radius * radius:
                    near |= pad[k + dr : k + dr + rows, k + dc : k + dc + cols]
        return ~near


def _runs(row: np.ndarray) -> list[tuple[int, int]]:
    """The [start, end) runs of True in a boolean row."""
    d = np.diff(np.concatenate([[0], row.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def load_map(path: str | Path) -> OccupancyMap:
    """A map_server map from its YAML file. ValueError naming the file and the problem: a
    missing image, a resolution that is not > 0, thresholds out of order, an unknown mode."""
    path = Path(path)
    try:
        meta = yaml.safe_load(path.read_text())
    except OSError as e:
        raise ValueError(f"map {path}: cannot be read ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise ValueError(f"map {path}: not YAML ({e})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"map {path}: not a map_server YAML file (no keys)")

    def need(key: str) -> Any:
        if key not in meta:
            raise ValueError(f"map {path}: no '{key}' (a map_server file has image, resolution, "
                             "origin, negate, occupied_thresh, free_thresh)")  # fmt: skip
        return meta[key]

    image = Path(str(need("image")))
    if not image.is_absolute():
        image = path.parent / image
    try:
        res = float(need("resolution"))
        origin = [float(v) for v in need("origin")]
        occ_t, free_t = float(need("occupied_thresh")), float(need("free_thresh"))
        negate = bool(int(meta.get("negate", 0)))
    except (TypeError, ValueError):
        raise ValueError(f"map {path}: resolution, origin, thresholds and negate must be "
                         "numbers") from None  # fmt: skip
    mode = str(meta.get("mode", "trinary"))
    if not (math.isfinite(res) and res > 0.0):
        raise ValueError(f"map {path}: resolution must be > 0 m per pixel, got {res}")
    if len(origin) != 3 or not all(map(math.isfinite, origin)):
        raise ValueError(f"map {path}: origin must be [x, y, yaw], got {meta['origin']}")
    if origin[2] != 0.0:
        raise ValueError(f"map {path}: origin yaw {origin[2]} is not supported (0 only: the "
                         "lattice moves along the map's axes)")  # fmt: skip
    if not 0.0 <= free_t < occ_t <= 1.0:
        raise ValueError(f"map {path}: thresholds must satisfy 0 <= free_thresh < "
                         f"occupied_thresh <= 1, got free_thresh {free_t}, occupied_thresh "
                         f"{occ_t}")  # fmt: skip
    if mode not in MODES:
        raise ValueError(f"map {path}: mode {mode!r} is none of {', '.join(MODES)}")
    if not image.is_file():
        raise ValueError(f"map {path}: its image {image} does not exist")
    data = classify(read_image(image, path), negate, occ_t, free_t, mode)
    return OccupancyMap(data, res, (origin[0], origin[1]), str(path))


def read_image(image: Path, path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The image's channels as floats in [0, 1], top row first: (colour channels of shape
    (h, w, c), alpha (h, w) or None)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(image) as im:
            im.load()
            bands = im.getbands()
            if im.mode not in ("L", "LA", "RGB", "RGBA", "P", "I", "I;16", "1"):
                im = im.convert("RGBA" if "A" in bands else "RGB")
            if im.mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            arr = np.asarray(im)
            scale = 65535.0 if im.mode.startswith("I") else 1.0 if im.mode == "1" else 255.0
            bands = im.getbands()
    except (OSError, UnidentifiedImageError) as e:
        raise ValueError(f"map {path}: its image {image} cannot be read ({e})") from None
    a = arr.astype(float) / scale
    if a.ndim == 2:
        return a[:, :, None], None
    if "A" in bands:
        return a[:, :, :-1], a[:, :, -1]
    return a, None


def classify(img: tuple[np.ndarray, np.ndarray | None], negate: bool, occ_t: float,
             free_t: float, mode: str) -> np.ndarray:  # fmt: skip
    """map_io's thresholds: the cells (0 / 100 / -1), bottom row first."""
    colour, alpha = img
    channels = [colour[:, :, i] for i in range(colour.shape[2])]
    if mode == "trinary" and alpha is not None:
        channels.append(alpha)  # map_io averages in the opacity (opaque = 1)
    shade = sum(channels) / len(channels)
    occ = shade if negate else 1.0 - shade
    data = np.full(shade.shape, UNKNOWN, dtype=np.int8)
    if mode == "raw":
        v = np.round(shade * 255.0)
        ok = (v >= FREE) & (v <= OCCUPIED)
        data[ok] = v[ok].astype(np.int8)
        data[(data > FREE) & (data < OCCUPIED)] = UNKNOWN  # partly occupied: not a free cell
    else:
        data[occ > occ_t] = OCCUPIED
        data[occ < free_t] = FREE
        if mode == "scale" and alpha is not None:
            data[alpha < 1.0] = UNKNOWN
    return data[::-1].copy()


def from_grid(data: Any, width: int, height: int, resolution: float,
              origin: tuple[float, float], source: str = "") -> OccupancyMap:  # fmt: skip
    """A nav_msgs/OccupancyGrid's ``data`` (row-major from the bottom row, -1 unknown, 0..100
    the occupancy: above 65 occupied, below 25 free, between unknown, as map_saver writes
    it) as a map. ValueError for a size that does not match or a resolution that is not > 0."""
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ValueError(f"occupancy grid {source}: resolution must be > 0, got {resolution}")
    d = np.asarray(data, dtype=np.int16)
    if d.size != width * height or width <= 0 or height <= 0:
        raise ValueError(f"occupancy grid {source}: {d.size} cells for {width} x {height}")
    d = d.reshape(height, width)
    out = np.full(d.shape, UNKNOWN, dtype=np.int8)
    out[(d >= 0) & (d <= 25)] = FREE
    out[(d >= 65) & (d <= 100)] = OCCUPIED
    return OccupancyMap(out, float(resolution), (float(origin[0]), float(origin[1])), source)


def save_map(m: OccupancyMap, stem: str | Path) -> Path:
    """``stem.pgm`` and ``stem.yaml`` as map_saver writes them (trinary: free 254, occupied 0,
    unknown 205), with the thresholds of Nav2's sample maps (occupied 0.65, free 0.196: the
    205 of an unknown cell reads back as unknown, where Nav2's map_saver default of 0.25 would
    read it as free); the YAML file's path."""
    from PIL import Image

    stem = Path(stem)
    px = np.full(m.data.shape, 205, dtype=np.uint8)
    px[m.data == FREE] = 254
    px[m.data == OCCUPIED] = 0
    Image.fromarray(px[::-1]).save(stem.with_suffix(".pgm"))
    meta = {
        "image": stem.with_suffix(".pgm").name,
        "mode": "trinary",
        "resolution": float(m.resolution),
        "origin": [float(m.origin[0]), float(m.origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    out = stem.with_suffix(".yaml")
    out.write_text(yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return out


def preview(
    m: OccupancyMap, path: str | Path, lattice: float = 0.0, radius: float = 0.0,
    regions: dict[str, Rect] | None = None, unknown_is_wall: bool = True,
) -> int:  # fmt: skip
    """A PNG of the map (walls black, unknown grey, free white; north up), with ``regions``
    (name -> rectangle in m: "goal" green, "start" blue) and, given the ``lattice`` step, its
    points (anchored half a step in from the origin) where a robot of ``radius`` fits as red
    dots. Returns how many such points there are."""
    from PIL import Image

    rgb = np.full((*m.data.shape, 3), 255, dtype=np.uint8)
    rgb[m.data == UNKNOWN] = (160, 160, 160)
    rgb[m.data == OCCUPIED] = (20, 20, 30)
    colours = {"goal": (120, 200, 120), "start": (150, 185, 240)}
    for name, (x0, y0, x1, y1) in (regions or {}).items():
        r0, c0 = m.cell(x0, y0)
        r1, c1 = m.cell(x1, y1)
        sub = rgb[max(r0, 0) : max(r1, 0), max(c0, 0) : max(c1, 0)]
        free = (sub == 255).all(axis=-1)
        sub[free] = colours.get(name, (230, 200, 120))
    free_points = 0
    if lattice > 0.0:
        clear = m.clearance(radius, unknown_is_wall)
        x0, y0, x1, y1 = m.bounds
        for x in np.arange(x0 + lattice / 2, x1, lattice):
            for y in np.arange(y0 + lattice / 2, y1, lattice):
                r, c = m.cell(x, y)
                if 0 <= r < clear.shape[0] and 0 <= c < clear.shape[1] and clear[r, c]:
                    free_points += 1
                    rgb[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = (210, 40, 40)
    scale = max(1, round(800 / max(m.data.shape)))
    img = Image.fromarray(rgb[::-1]).resize(
        (m.data.shape[1] * scale, m.data.shape[0] * scale), Image.NEAREST
    )
    img.save(path)
    return free_points
