"""Draws the example office map (``config/maps/office.pgm`` and ``.yaml``): 20 m x 15 m at
0.05 m a pixel, as map_saver writes a map (free 254, walls 0, unknown 205). Eight rooms either
side of a corridor along the middle, each with a door 1 m wide (two lattice steps of 0.5 m)
onto it, 0.1 m walls; outside the building, unknown.

    python docs/draw_office.py      # rewrites the two files in config/maps/
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tdavq_ros.training.maps import FREE, OCCUPIED, UNKNOWN, OccupancyMap, save_map  # noqa: E402

RES, W, H = 0.05, 20.0, 15.0
BUILDING = (1.0, 1.0, 19.0, 14.0)  # x0, y0, x1, y1 (m): the walls' outer faces
CORRIDOR = (6.5, 8.5)  # its y extent (m)
ROOM_X = (1.0, 5.5, 10.0, 14.5, 19.0)  # the rooms' dividing walls (centres, m)
WALL = 0.1


def office() -> OccupancyMap:
    rows, cols = round(H / RES), round(W / RES)
    data = np.full((rows, cols), UNKNOWN, dtype=np.int8)

    def fill(x0: float, y0: float, x1: float, y1: float, v: int) -> None:
        data[round(y0 / RES) : round(y1 / RES), round(x0 / RES) : round(x1 / RES)] = v

    x0, y0, x1, y1 = BUILDING
    fill(x0, y0, x1, y1, OCCUPIED)
    fill(x0 + WALL, y0 + WALL, x1 - WALL, y1 - WALL, FREE)
    c0, c1 = CORRIDOR
    fill(x0, c0 - WALL / 2, x1, c0 + WALL / 2, OCCUPIED)  # the corridor's walls
    fill(x0, c1 - WALL / 2, x1, c1 + WALL / 2, OCCUPIED)
    for x in ROOM_X[1:-1]:  # the walls between rooms, either side of the corridor
        fill(x - WALL / 2, y0, x + WALL / 2, c0, OCCUPIED)
        fill(x - WALL / 2, c1, x + WALL / 2, y1, OCCUPIED)
    for a, b in itertools.pairwise(ROOM_X):  # a door 1 m wide in the middle of each side
        mid = round((a + b) / 2 * 2) / 2  # on a whole half metre
        fill(mid - 0.5, c0 - WALL, mid + 0.5, c0 + WALL, FREE)
        fill(mid - 0.5, c1 - WALL, mid + 0.5, c1 + WALL, FREE)
    return OccupancyMap(data, RES, (0.0, 0.0), "docs/draw_office.py")


if __name__ == "__main__":
    out = save_map(office(), ROOT / "config" / "maps" / "office")
    print(f"wrote {out} and {out.with_suffix('.pgm')}")
