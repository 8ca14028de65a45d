"""Ground-truth probe labels of a camera pose, computed from a house's geometry (no rendering).

A pose is ``(x, y, heading)`` in world metres and radians (heading 0 looks along +x, as
:class:`crl_bench.envs.nav_base.NavEnv`), with a camera pitch (radians, positive looks up) and the
embodiment's camera height and field of view (:class:`crl_bench.envs.nav_base.AgentConfig`).

* room type: the type of the room whose footprint holds the camera (index into
  :data:`ROOM_TYPES`);
* free space ahead: distance straight ahead along the heading to the first cell of the house's
  occupancy grid (``House.free``: walls and furniture footprints) that is not free, capped at
  :data:`FREE_SPACE_MAX`, binned by :data:`FREE_SPACE_EDGES`;
* object presence: which of the 17 categories (:data:`CATEGORIES`) are visible. An instance is
  visible when a fraction of at least ``min_fraction`` of points spread through its bounding box
  lies inside the camera frustum with a line of sight to the camera (no wall cell of
  ``House.wall_free`` on the floor-plan segment between them), and those points cover a
  projected box of at least ``min_area`` of the image. Walls occlude; furniture does not (as
  ObjectNav's view points), and door lintels are ignored (objects are below door height).
"""

from __future__ import annotations

import math

import numpy as np

from crl_bench.embodiment import AgentConfig
from crl_bench.scenes.furniture import CATEGORIES, ROOM_TYPES

__all__ = [
    "CATEGORIES",
    "FREE_SPACE_EDGES",
    "FREE_SPACE_MAX",
    "FREE_SPACE_NAMES",
    "ROOM_TYPES",
    "free_distance",
    "free_space_bin",
    "room_type_at",
    "visible_objects",
]

FREE_SPACE_EDGES = (0.5, 1.0, 2.0, 3.5)
"""Bin edges (m) of the free-space-ahead label: 5 bins, ``< 0.5``, ``0.5-1``, ``1-2``, ``2-3.5``, ``>= 3.5``."""
FREE_SPACE_NAMES = ("<0.5m", "0.5-1m", "1-2m", "2-3.5m", ">=3.5m")
FREE_SPACE_MAX = 8.0
"""Free space ahead is measured up to this distance (m)."""
NEAR = 0.05
"""The camera's near clipping plane (m), as the envs' camera."""
_STEP = 0.025  # ray-march step (m): half a grid cell, so no 0.1 m wall is stepped over
_BOX_FRACTIONS = np.array([-0.75, -0.25, 0.25, 0.75])
_HEIGHT_FRACTIONS = np.array([0.125, 0.375, 0.625, 0.875])


def room_type_at(house, xy) -> np.ndarray:
    """Room type index (into :data:`ROOM_TYPES`) of the room holding each point ``xy`` (..., 2); -1 outside."""
    xy = np.asarray(xy, dtype=np.float64)
    out = np.full(xy.shape[:-1], -1, dtype=np.int64)
    for room in reversed(house.rooms):  # the first room that holds a point wins, as House.room_at
        x0, y0, x1, y1 = room.bounds
        inside = (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)
        out[inside] = ROOM_TYPES.index(room.type)
    return out


def _cells_free(mask: np.ndarray, res: float, pts: np.ndarray) -> np.ndarray:
    """``mask`` at world points (..., 2); points outside the grid count as not free."""
    ix = np.floor(pts[..., 0] / res).astype(np.int64)
    iy = np.floor(pts[..., 1] / res).astype(np.int64)
    inside = (ix >= 0) & (iy >= 0) & (ix < mask.shape[1]) & (iy < mask.shape[0])
    out = np.zeros(ix.shape, dtype=bool)
    out[inside] = mask[iy[inside], ix[inside]]
    return out


def free_distance(house, xy, heading, max_distance: float = FREE_SPACE_MAX) -> np.ndarray:
    """Free distance (m) straight ahead of poses ``xy`` (N, 2), ``heading`` (N,) on ``house.free``.

    The ray is marched in steps of 2.5 cm from the camera; the distance is that of the last free
    sample before the first occupied one (``max_distance`` if none within it).
    """
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    heading = np.atleast_1d(np.asarray(heading, dtype=np.float64))
    ts = np.arange(1, int(math.ceil(max_distance / _STEP)) + 1) * _STEP
    d = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    pts = xy[:, None, :] + ts[None, :, None] * d[:, None, :]
    free = _cells_free(house.free, house.config.grid_resolution, pts)
    blocked = ~free
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), len(ts))
    return np.where(first == len(ts), max_distance, np.concatenate([[0.0], ts])[first])


def free_space_bin(distance) -> np.ndarray:
    """Bin index (0..4) of free distances (m) by :data:`FREE_SPACE_EDGES`."""
    return np.digitize(np.asarray(distance, dtype=np.float64), FREE_SPACE_EDGES).astype(np.int64)


def _object_points(house) -> tuple[np.ndarray, np.ndarray]:
    """Sample points (K, 64, 3) in every instance's bounding box and their category ids (K,)."""
    key = ("probe_object_points",)
    if key not in house.cache:
        fx, fy, fz = np.meshgrid(_BOX_FRACTIONS, _BOX_FRACTIONS, _HEIGHT_FRACTIONS, indexing="ij")
        pts, cats = [], []
        for o in house.objects:
            (ox, oy), (ex, ey) = o.position, o.half_extent
            pts.append(np.stack([ox + fx.ravel() * ex, oy + fy.ravel() * ey, fz.ravel() * o.height], axis=-1))
            cats.append(CATEGORIES.index(o.category))
        house.cache[key] = (np.asarray(pts, dtype=np.float64).reshape(-1, fx.size, 3), np.asarray(cats, np.int64))
    return house.cache[key]


def _line_of_sight(house, cam_xy: np.ndarray, pts_xy: np.ndarray) -> np.ndarray:
    """Whether no wall cell lies on the floor-plan segment camera -> each point (M, 2)."""
    if len(pts_xy) == 0:
        return np.zeros(0, dtype=bool)
    dist = np.linalg.norm(pts_xy - cam_xy, axis=-1)
    n = int(math.ceil(dist.max() / _STEP)) + 1
    ts = np.linspace(0.0, 1.0, n + 1)[1:-1] if n > 1 else np.zeros(0)
    seg = cam_xy + ts[None, :, None] * (pts_xy - cam_xy)[:, None, :]
    return _cells_free(house.wall_free, house.config.grid_resolution, seg).all(axis=1)


def visible_objects(house, xy, heading: float, pitch: float = 0.0, agent: AgentConfig | None = None,
                    min_fraction: float = 0.2, min_area: float = 0.002, max_distance: float = 12.0) -> np.ndarray:
    """Object presence of one camera pose: a (17,) bool vector over :data:`CATEGORIES`.

    Args:
        house: a :class:`crl_bench.scenes.house.House`.
        xy: camera position (x, y) in metres.
        heading: camera heading (radians).
        pitch: camera pitch (radians, positive looks up).
        agent: embodiment (camera height and horizontal field of view; square images); default
            :class:`~crl_bench.envs.nav_base.AgentConfig`.
        min_fraction: an instance is visible when at least this fraction of its sample points is in
            the frustum with a line of sight ...
        min_area: ... and those points span a projected box of at least this fraction of the image.
        max_distance: instances whose points are all farther than this (m) are not visible.
    """
    agent = agent or AgentConfig()
    pts, cats = _object_points(house)
    out = np.zeros(len(CATEGORIES), dtype=bool)
    if len(cats) == 0:
        return out
    cam = np.array([xy[0], xy[1], agent.camera_height], dtype=np.float64)
    ch, sh, cp, sp = math.cos(heading), math.sin(heading), math.cos(pitch), math.sin(pitch)
    fwd = np.array([cp * ch, cp * sh, sp])
    left = np.array([-sh, ch, 0.0])
    up = np.array([-sp * ch, -sp * sh, cp])
    rel = pts - cam
    z, x, y = rel @ fwd, rel @ left, rel @ up
    tan = math.tan(math.radians(agent.hfov) / 2)
    in_view = (z > NEAR) & (np.abs(x) <= z * tan) & (np.abs(y) <= z * tan)
    in_view &= np.linalg.norm(rel[..., :2], axis=-1) <= max_distance
    cand = np.nonzero(in_view.mean(axis=1) >= min_fraction)[0]
    if len(cand) == 0:
        return out
    per_column = len(_HEIGHT_FRACTIONS)  # points at the heights of one floor-plan spot share its line of sight
    spots = pts[cand, ::per_column, :2]
    los = _line_of_sight(house, cam[:2], spots.reshape(-1, 2)).reshape(spots.shape[:2])
    sight = in_view[cand] & np.repeat(los, per_column, axis=1)
    seen = sight.mean(axis=1) >= min_fraction
    cand, sight = cand[seen], sight[seen]
    if len(cand) == 0:
        return out
    zs = np.where(sight, z[cand], 1.0)
    u = np.where(sight, x[cand] / (zs * tan), np.nan)  # image coordinates in [-1, 1]
    v = np.where(sight, y[cand] / (zs * tan), np.nan)
    area = (np.nanmax(u, axis=1) - np.nanmin(u, axis=1)) * (np.nanmax(v, axis=1) - np.nanmin(v, axis=1)) / 4
    ok = area >= min_area
    out[cats[cand[ok]]] = True
    return out
