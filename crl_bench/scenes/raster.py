"""Top-down raster maps of houses as uint8 images (fast; for video frames, no matplotlib).

One pixel per occupancy-grid cell (5 cm), row 0 at the top (north up: +y is up, +x right). Rooms
are coloured by type, walls dark, furniture brown; goal cells and paths are drawn on top.
"""

from __future__ import annotations

import numpy as np

from crl_bench.scenes.house import House

ROOM_COLORS = {
    "bedroom": "#cfe3ff", "bathroom": "#d5f5f0", "kitchen": "#fff1c9", "living_room": "#e6f7d4",
    "dining_room": "#ffe0d6", "office": "#ece1ff", "hallway": "#eeeeee",
}
"""Map colour of each room type."""
WALL = (51, 51, 51)
FURNITURE = (176, 138, 90)
GOAL = (44, 160, 44)
PATH = (31, 119, 180)


def hex_rgb(color: str) -> tuple[int, int, int]:
    """``"#rrggbb"`` -> (r, g, b)."""
    return tuple(int(color[i:i + 2], 16) for i in (1, 3, 5))


def house_map(house: House) -> np.ndarray:
    """(H, W, 3) uint8 map of a house, one pixel per grid cell, north up; cached in ``house.cache``."""
    key = ("raster_map",)
    if key in house.cache:
        return house.cache[key]
    res = house.config.grid_resolution
    h, w = house.free.shape
    img = np.zeros((h, w, 3), dtype=np.uint8)
    img[:] = WALL
    ys, xs = (np.arange(h) + 0.5) * res, (np.arange(w) + 0.5) * res
    for room in house.rooms:
        x0, y0, x1, y1 = room.bounds
        rows, cols = (ys >= y0) & (ys < y1), (xs >= x0) & (xs < x1)
        img[np.ix_(rows, cols)] = hex_rgb(ROOM_COLORS.get(room.type, "#dddddd"))
    img[~house.wall_free] = WALL
    img[house.wall_free & ~house.free] = FURNITURE
    house.cache[key] = img[::-1].copy()
    return house.cache[key]


def to_pixel(xy, shape: tuple[int, int], resolution: float) -> np.ndarray:
    """World positions (..., 2) -> (row, col) pixels (..., 2) of a north-up map of ``shape``."""
    xy = np.asarray(xy, dtype=float)
    col = np.floor(xy[..., 0] / resolution)
    row = shape[0] - 1 - np.floor(xy[..., 1] / resolution)
    return np.stack([np.clip(row, 0, shape[0] - 1), np.clip(col, 0, shape[1] - 1)], axis=-1).astype(int)
