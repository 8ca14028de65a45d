"""Furniture placement of a procedural house (:func:`crl_bench.scenes.house.generate_house`): by
room type, each piece posed against a wall or free-standing, kept only where the room's doors stay
connected and most of the room reachable for the agent."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import ndimage

from crl_bench.scenes import furniture as furn
from crl_bench.scenes.geodesic import erode, open_mask


class Placement(NamedTuple):
    """One placed piece: the fields of :class:`crl_bench.scenes.house.ObjectInstance` after its id."""

    category: str
    room_id: int
    position: tuple[float, float]
    yaw: float
    half_extent: tuple[float, float]
    height: float
    model_seed: int


def fill_rect(grid: np.ndarray, rect, res: float, value: bool) -> None:
    """Set the cells of ``grid`` (resolution ``res``) that the rectangle ``(x0, y0, x1, y1)`` covers."""
    x0, y0, x1, y1 = rect
    ix0, iy0 = int(np.floor(x0 / res + 1e-6)), int(np.floor(y0 / res + 1e-6))
    ix1, iy1 = int(np.ceil(x1 / res - 1e-6)), int(np.ceil(y1 / res - 1e-6))
    grid[max(iy0, 0):max(iy1, 0), max(ix0, 0):max(ix1, 0)] = value


def _candidate_pose(rng, category: str, half_extent, interior):
    """A random pose (position, yaw, world half extents) for a model inside a room interior."""
    ix0, iy0, ix1, iy1 = interior
    hx, hy = half_extent
    if category in furn.WALL_BACKED:
        side = int(rng.integers(4))  # back to the north / south / east / west wall
        yaw = (0.0, np.pi, -np.pi / 2, np.pi / 2)[side]
        ex, ey = (hx, hy) if side < 2 else (hy, hx)
        if ix1 - ix0 < 2 * ex or iy1 - iy0 < 2 * ey:
            return None
        pos = [(rng.uniform(ix0 + ex, ix1 - ex), iy1 - ey - 0.02),
               (rng.uniform(ix0 + ex, ix1 - ex), iy0 + ey + 0.02),
               (ix1 - ex - 0.02, rng.uniform(iy0 + ey, iy1 - ey)),
               (ix0 + ex + 0.02, rng.uniform(iy0 + ey, iy1 - ey))][side]
    else:
        k = int(rng.integers(4))
        yaw = k * np.pi / 2
        ex, ey = (hx, hy) if k % 2 == 0 else (hy, hx)
        margin = 0.45
        if ix1 - ix0 < 2 * (ex + margin) or iy1 - iy0 < 2 * (ey + margin):
            return None
        pos = (rng.uniform(ix0 + ex + margin, ix1 - ex - margin), rng.uniform(iy0 + ey + margin, iy1 - ey - margin))
    return (float(pos[0]), float(pos[1])), float(yaw), (float(ex), float(ey))


def _door_points(room, doors, inset: float = 0.4) -> list[tuple[float, float]]:
    """A point just inside ``room`` in front of each of its doors."""
    x0, y0, x1, y1 = room.bounds
    out = []
    for d in doors:
        if room.id not in d.rooms:
            continue
        mid = 0.5 * (d.span[0] + d.span[1])
        if d.axis == "x":
            out.append((d.line + (inset if abs(d.line - x0) < 1e-6 else -inset), mid))
        else:
            out.append((mid, d.line + (inset if abs(d.line - y0) < 1e-6 else -inset)))
    return out


def _room_connected(free, room, door_pts, cfg) -> bool:
    """Whether, inside the room, all its doors stay in one navigable region covering most of it."""
    res = cfg.grid_resolution
    x0, y0, x1, y1 = room.bounds
    r0, c0 = int(np.floor(y0 / res)), int(np.floor(x0 / res))
    sub = free[r0:int(np.ceil(y1 / res)), c0:int(np.ceil(x1 / res))]
    nav = open_mask(erode(sub, cfg.clearance_radius, res), 0.5 * cfg.min_passage, res)
    labels, n = ndimage.label(nav)
    if n == 0:
        return False
    cells = [(int(np.clip(py / res - r0, 0, sub.shape[0] - 1)), int(np.clip(px / res - c0, 0, sub.shape[1] - 1)))
             for px, py in door_pts]
    ids = {int(labels[c]) for c in cells}
    if len(ids) > 1 or 0 in ids:
        return False
    main = ids.pop() if ids else int(np.argmax(np.bincount(labels.ravel())[1:]) + 1)
    return (labels == main).sum() >= cfg.min_room_reachable * nav.sum()


def place_furniture(rng, rooms, doors, free, cfg) -> list[Placement]:
    """Place furniture by room type (``rooms``, ``doors``: a house's; ``free``: its free-floor grid,
    updated in place; ``cfg``: its :class:`~crl_bench.scenes.house.HouseConfig`); every placement
    keeps the room's doors connected (for an agent of ``cfg.clearance_radius``) and most of the room
    reachable, or is retried elsewhere."""
    res = cfg.grid_resolution
    reserved = np.zeros_like(free)  # door clearances and placed furniture
    for d in doors:  # keep the area in front of every door clear on both sides
        depth = 0.9
        if d.axis == "x":
            rect = (d.line - depth, d.span[0] - 0.1, d.line + depth, d.span[1] + 0.1)
        else:
            rect = (d.span[0] - 0.1, d.line - depth, d.span[1] + 0.1, d.line + depth)
        fill_rect(reserved, rect, res, True)
    objects: list[Placement] = []
    t = 0.5 * cfg.wall_thickness
    for room in rooms:
        x0, y0, x1, y1 = room.bounds
        interior = (x0 + t, y0 + t, x1 - t, y1 - t)
        door_pts = _door_points(room, doors)
        for category, lo, hi in furn.categories_for_room(room.type):
            for _ in range(int(rng.integers(lo, hi + 1))):
                seed = int(rng.integers(2**31))
                model = furn.make_furniture(category, np.random.default_rng(seed))
                for _attempt in range(25):
                    pose = _candidate_pose(rng, category, model.half_extent, interior)
                    if pose is None:
                        continue
                    pos, yaw, (ex, ey) = pose
                    rect = (pos[0] - ex, pos[1] - ey, pos[0] + ex, pos[1] + ey)
                    probe = np.zeros_like(reserved)
                    fill_rect(probe, (rect[0] - 0.1, rect[1] - 0.1, rect[2] + 0.1, rect[3] + 0.1), res, True)
                    if np.any(probe & reserved):
                        continue
                    trial = free.copy()
                    fill_rect(trial, rect, res, False)
                    if not _room_connected(trial, room, door_pts, cfg):
                        continue
                    free[:] = trial
                    fill_rect(reserved, rect, res, True)
                    objects.append(Placement(category, room.id, pos, yaw, (ex, ey), float(model.height), seed))
                    break
    return objects
