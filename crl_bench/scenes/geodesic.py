"""Occupancy grids and geodesic distances (shortest paths on the grid).

The grid is indexed ``[row, col] = [iy, ix]``; cell ``(iy, ix)`` covers
``x in [x0 + ix*res, x0 + (ix+1)*res)`` and likewise for y. Shortest paths use a 16-neighbourhood
(king moves plus knight moves, Euclidean edge lengths, no corner cutting), whose lengths
over-estimate the true Euclidean geodesic by at most ~2.7% instead of 8% for 8-connectivity.
Distances come from ``scipy.sparse.csgraph.dijkstra``; unreachable cells are ``inf`` and never
reach a metric because episodes are only sampled where the goal is reachable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

# (dy, dx) offsets of the 16-neighbourhood, and for each the cells that the move passes through
# (which must also be navigable: no cutting corners through walls).
_MOVES: list[tuple[int, int, tuple[tuple[int, int], ...]]] = []
for _dy, _dx in [(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (2, -1), (1, -2)]:
    if abs(_dy) + abs(_dx) == 1:
        _via: tuple[tuple[int, int], ...] = ()
    elif abs(_dy) == 1 and abs(_dx) == 1:
        _via = ((_dy, 0), (0, _dx))
    elif abs(_dx) == 2:
        _via = ((0, _dx // 2), (_dy, _dx // 2))
    else:
        _via = ((_dy // 2, 0), (_dy // 2, _dx))
    _MOVES.append((_dy, _dx, _via))


@dataclass
class Grid:
    """A boolean navigability grid with its placement in the world.

    Attributes:
        nav: (H, W) bool, True where the agent's centre may be.
        origin: world (x, y) of the corner of cell (0, 0).
        resolution: cell size in metres.
    """

    nav: np.ndarray
    origin: tuple[float, float]
    resolution: float
    _graph: csr_matrix | None = field(default=None, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.nav.shape

    def to_cell(self, xy) -> np.ndarray:
        """World positions (..., 2) -> integer cells (..., 2) as (iy, ix), clipped to the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        ix = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        ix = np.clip(ix, 0, self.nav.shape[1] - 1)
        iy = np.clip(iy, 0, self.nav.shape[0] - 1)
        return np.stack([iy, ix], axis=-1)

    def to_world(self, cells) -> np.ndarray:
        """Cells (..., 2) as (iy, ix) -> world (x, y) of the cell centres."""
        cells = np.asarray(cells)
        x = self.origin[0] + (cells[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (cells[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def is_navigable(self, xy) -> np.ndarray:
        """True where world positions (..., 2) fall in a navigable cell (False outside the grid)."""
        xy = np.asarray(xy, dtype=np.float64)
        ix = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        iy = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (ix >= 0) & (iy >= 0) & (ix < self.nav.shape[1]) & (iy < self.nav.shape[0])
        out = np.zeros(ix.shape, dtype=bool)
        out[inside] = self.nav[iy[inside], ix[inside]]
        return out

    def graph(self) -> csr_matrix:
        """The 16-neighbourhood graph over navigable cells (nodes are flat cell indices), with both
        directions of every edge stored (so Dijkstra runs on it as a directed graph, without the
        transpose scipy builds per call for an undirected one)."""
        if self._graph is None:
            self._graph = _build_graph(self.nav, self.resolution)
        return self._graph

    def distance_field(self, sources, limit: float | None = None) -> np.ndarray:
        """Geodesic distance (metres) from every cell to the nearest of ``sources`` ((K, 2) cells).

        Non-navigable and unreachable cells are ``inf``. With ``limit``, the search stops there:
        cells farther than ``limit`` are ``inf`` too, and every finite value equals the full
        field's bit for bit (Dijkstra settles cells in order of distance, so the cells within
        ``limit`` see the same relaxations), at a fraction of the cost for a small ``limit``.
        """
        dist, _ = self._dijkstra(sources, predecessors=False, limit=limit)
        return dist

    def shortest_path(self, start_cell, sources) -> np.ndarray:
        """Cells (L, 2) of a shortest path from ``start_cell`` to the nearest source cell."""
        dist, pred = self._dijkstra(sources, predecessors=True)
        h, w = self.nav.shape
        node = int(start_cell[0]) * w + int(start_cell[1])
        if not np.isfinite(dist.reshape(-1)[node]):
            raise ValueError(f"no path from cell {tuple(start_cell)} to the goal")
        path = [node]
        flat_pred = pred.reshape(-1)
        while flat_pred[node] >= 0:
            node = int(flat_pred[node])
            path.append(node)
        path = np.array(path)
        return np.stack([path // w, path % w], axis=1)

    def _dijkstra(self, sources, predecessors: bool, limit: float | None = None):
        sources = np.asarray(sources, dtype=np.int64).reshape(-1, 2)
        if len(sources) == 0:
            raise ValueError("distance_field needs at least one source cell")
        h, w = self.nav.shape
        flat = sources[:, 0] * w + sources[:, 1]
        flat = np.unique(flat[self.nav.reshape(-1)[flat]])
        if len(flat) == 0:
            raise ValueError("none of the source cells is navigable")
        out = dijkstra(self.graph(), directed=True, indices=flat, min_only=True,
                       return_predecessors=predecessors, limit=np.inf if limit is None else float(limit))
        if predecessors:
            dist, pred, _ = out
            return dist.reshape(h, w).astype(np.float32), pred.reshape(h, w)
        return out.reshape(h, w).astype(np.float32), None


def _build_graph(nav: np.ndarray, resolution: float) -> csr_matrix:
    h, w = nav.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, weights = [], [], []
    pad = 2
    padded = np.zeros((h + 2 * pad, w + 2 * pad), dtype=bool)
    padded[pad:-pad, pad:-pad] = nav

    def shifted(dy, dx):
        return padded[pad + dy: pad + dy + h, pad + dx: pad + dx + w]

    for dy, dx, via in _MOVES:
        ok = nav & shifted(dy, dx)
        for vy, vx in via:
            ok &= shifted(vy, vx)
        src = idx[ok]
        iy, ix = np.nonzero(ok)
        dst = (iy + dy) * w + (ix + dx)
        rows.append(src)
        cols.append(dst)
        weights.append(np.full(len(src), np.hypot(dy, dx) * resolution))
    rows, cols, weights = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    rows, cols, weights = np.concatenate([rows, cols]), np.concatenate([cols, rows]), np.concatenate([weights] * 2)
    return csr_matrix((weights, (rows, cols)), shape=(h * w, h * w))


def erode(free: np.ndarray, radius_m: float, resolution: float) -> np.ndarray:
    """Cells whose centre is farther than ``radius_m`` from any non-free cell."""
    # distance from each free cell centre to the nearest blocked cell centre, minus half a cell
    # to get the distance to that cell's boundary.
    dist = ndimage.distance_transform_edt(free) * resolution - 0.5 * resolution
    return free & (dist >= radius_m)


def open_mask(mask: np.ndarray, radius_m: float, resolution: float) -> np.ndarray:
    """Morphological opening by a disk: removes passages and pockets narrower than ``2 * radius_m``."""
    if radius_m <= 0:
        return mask.copy()
    core = ndimage.distance_transform_edt(mask) * resolution > radius_m
    return mask & (ndimage.distance_transform_edt(~core) * resolution <= radius_m + 1e-9)


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 4-connected component of a boolean mask.

    4-connectivity equals connectivity in the path graph, whose diagonal and knight moves
    require the cells they pass through to be navigable too.
    """
    labels, n = ndimage.label(mask)
    if n == 0:
        return mask.copy()
    sizes = ndimage.sum(mask, labels, index=np.arange(1, n + 1))
    return labels == (1 + int(np.argmax(sizes)))
