"""A user's own room: the maze world over a map_server map (``world: map``).

The map (``tdavq_ros/training/maps.py``) is the walls: its occupied cells, and its unknown ones
unless ``map_unknown: free``, merged into few boxes for PyBullet's ray casts, with a frame of
wall around its edge; where a round robot fits is judged against the wall cells as the exact
squares they are (a raster of clearances at the cells' centres would put walls up to half a
cell's diagonal nearer, and a realistic base would touch them in free space). Everything else is
the maze world's: four compass moves of ``step`` (the lattice step), the starts the free lattice
points of the start region (the lattice anchored at the map's origin, half a step in), goal and
bumps judged by the same code. A map's units are its metres (``unit`` 1.0).

A map that cannot be a task says so, naming the problem: a start or goal region with no free
lattice point (inside walls, or within ``robot_radius`` of them), or no path from any start to
the goal (searched over the lattice with the world's own motion check).
"""

from __future__ import annotations

import numpy as np

from tdavq_ros.training.maps import OccupancyMap, load_map

from .maze import MazeWorld, Rect
from .params import WorldParams, rects


class MapWorld(MazeWorld):
    """The maze world whose walls are a map's."""

    def __init__(self, params: WorldParams, render_mode: str | None = None) -> None:
        self.map: OccupancyMap = load_map(params.map)
        self._unknown_wall = params.map_unknown == "wall"
        self._walls = self.map.walls(self._unknown_wall)
        self._check_regions(params)
        super().__init__(params, render_mode)
        if not self._lattice_in(self.goal):
            raise ValueError(
                f"map {params.map}: the goal region {list(params.goal)} has no free lattice point "
                f"(inside walls, or within robot_radius {params.robot_radius} m of them)"
            )
        if self.shortest_path() < 0:
            raise ValueError(
                f"map {params.map}: no free path from any start to the goal {list(params.goal)} "
                f"(moves of {params.step} m, robot_radius {params.robot_radius} m)"
            )

    def _check_regions(self, p: WorldParams) -> None:
        x0, y0, x1, y1 = self.map.bounds
        for name in ("goal", "start"):
            r = rects(list(getattr(p, name)), name)[0]
            if r[2] <= x0 or r[0] >= x1 or r[3] <= y0 or r[1] >= y1:
                raise ValueError(
                    f"map {p.map}: the {name} region {list(r)} lies outside the map "
                    f"{[x0, y0, x1, y1]} (map metres)"
                )

    def _extent(self) -> tuple[float, float, float, float]:
        x0, y0, x1, y1 = self.map.bounds
        return x0, y0, x1 - x0, y1 - y0

    def _layout(self) -> list[Rect]:
        x0, y0, x1, y1 = self.map.bounds
        t = 1.0
        frame = [(x0 - t, y0 - t, x1 + t, y0), (x0 - t, y1, x1 + t, y1 + t),
                 (x0 - t, y0, x0, y1), (x1, y0, x1 + t, y1)]  # fmt: skip
        return frame + self.map.boxes(self._unknown_wall) + rects(list(self.params.walls), "walls")

    def is_free(self, x: float, y: float) -> bool:
        """A robot centred at (x, y) m is farther than its radius from every wall cell (each an
        exact square of the map) and from the map's edge; ``walls`` given besides the map are
        checked exactly too. Only the cells within reach are looked at."""
        rad = self.params.robot_radius
        m = self.map
        x0, y0, x1, y1 = m.bounds
        if not (x0 + rad < x < x1 - rad and y0 + rad < y < y1 - rad):
            return False
        s, (ox, oy) = m.resolution, m.origin
        r, c = m.cell(x, y)
        k = int(rad / s) + 1
        r0, c0 = max(r - k, 0), max(c - k, 0)
        win = self._walls[r0 : r + k + 1, c0 : c + k + 1]
        if win.any():
            rows, cols = np.nonzero(win)
            cx0 = ox + (cols + c0) * s  # each wall cell's square
            cy0 = oy + (rows + r0) * s
            dx = np.maximum(np.maximum(cx0 - x, 0.0), x - (cx0 + s))
            dy = np.maximum(np.maximum(cy0 - y, 0.0), y - (cy0 + s))
            if (dx * dx + dy * dy <= rad * rad).any():
                return False
        for wx0, wy0, wx1, wy1 in rects(list(self.params.walls), "walls"):
            dx, dy = max(wx0 - x, 0.0, x - wx1), max(wy0 - y, 0.0, y - wy1)
            if dx * dx + dy * dy <= rad * rad:
                return False
        return True

    def occupancy(self, res: float = 0.5) -> tuple[np.ndarray, float, float, float]:
        """The map's own cells (walls: occupied and, by default, unknown)."""
        return self.map.walls(self._unknown_wall), self.map.origin[0], self.map.origin[1], \
            self.map.resolution  # fmt: skip
