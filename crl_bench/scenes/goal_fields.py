"""Geodesic distance fields to a task's goals, cached per house.

A field holds, for every cell of a house's occupancy grid, the geodesic distance to the nearest
goal cell (:meth:`crl_bench.scenes.geodesic.Grid.distance_field`). Episodes in one house share
fields (ObjectNav's goals are categories, so a house has a few; Dijkstra costs 3-5 ms a field), so
they are cached in ``house.cache`` (~0.2 MB a field), bounded per kind because point goals rarely
repeat. A *limited* field stops the search at a distance (its finite values are exact): enough
to draw random starts within a distance range, and ~10x cheaper in large houses.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

GoalCells = Callable[..., np.ndarray]
"""``goal_cells(house, grid, goal) -> (K, 2)`` cells the distance is measured to (a task hook)."""


def put_bounded(cache: dict, key: tuple, value, limit: int = 32):
    """Store ``value`` under ``key`` in a house cache; first, if more than ``limit`` entries of the
    same kind (``key[0]``) are held, drop them all. Returns ``value``."""
    same = [k for k in cache if k[0] == key[0]]
    if len(same) > limit:
        for k in same:
            del cache[k]
    cache[key] = value
    return value


class GoalFields:
    """The distance fields of one task's goals (its ``goal_cells`` hook, its agent radius)."""

    def __init__(self, goal_cells: GoalCells, agent_radius: float):
        self.goal_cells = goal_cells
        self.agent_radius = agent_radius

    def key(self, goal: dict) -> tuple:
        """The cache key of a goal's full field."""
        return ("distance_field", self.agent_radius, repr(sorted(goal.items())))

    def field(self, house, grid, goal: dict, limit: float | None = None) -> np.ndarray:
        """Geodesic distance (H, W) to ``goal`` from every cell. With ``limit``, cells farther than
        ``limit`` may be ``inf``; the full field is returned instead when it is cached."""
        key = self.key(goal)
        if key in house.cache:
            return house.cache[key]
        if limit is None:
            return put_bounded(house.cache, key, grid.distance_field(self.goal_cells(house, grid, goal)))
        lkey = ("limited_distance_field", self.agent_radius, float(limit), key[2])
        if lkey not in house.cache:
            put_bounded(house.cache, lkey, grid.distance_field(self.goal_cells(house, grid, goal), limit=limit))
        return house.cache[lkey]

    def is_full(self, house, goal: dict, field: np.ndarray) -> bool:
        """Whether ``field`` (returned by :meth:`field`) is the goal's full field."""
        return field is house.cache.get(self.key(goal))

    def start_candidates(self, house, grid, goal: dict | None,
                         distance_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Navigable cells (K, 2) whose geodesic distance to ``goal`` lies in ``distance_range``,
        and those distances; every navigable cell (distance 0) when ``goal`` is None (no goal).
        Cached per house, goal and range."""
        nav_key = ("nav_cells", self.agent_radius)
        if nav_key not in house.cache:
            house.cache[nav_key] = np.argwhere(grid.nav)
        nav_cells = house.cache[nav_key]
        if goal is None:
            return nav_cells, np.zeros(len(nav_cells))
        key = ("start_candidates", self.agent_radius, tuple(distance_range), repr(sorted(goal.items())))
        if key in house.cache:
            return house.cache[key]
        field = self.field(house, grid, goal, limit=candidate_limit(distance_range))
        dists = field[nav_cells[:, 0], nav_cells[:, 1]]
        lo, hi = distance_range
        ok = np.isfinite(dists) & (dists >= lo) & (dists <= hi)
        return put_bounded(house.cache, key, (nav_cells[ok], dists[ok]))


def candidate_limit(distance_range: tuple[float, float]) -> float:
    """Where the search for random starts may stop: just past the range's upper end (the margin
    keeps every cell whose float32 distance rounds to <= the end)."""
    return float(distance_range[1]) * (1 + 1e-6)


class GoalFieldBatch:
    """The goal distance fields of N envs as one (N, H, W) tensor, for batched lookups.

    A field may be *limited* (random starts are drawn within a limited field); it is replaced by the
    full one when an agent walks beyond it (:meth:`distance`) or on request (:meth:`load_full`).
    """

    def __init__(self, fields: GoalFields, grid_batch):
        self.fields, self.grid_batch = fields, grid_batch
        self.tensor = torch.full(grid_batch.shape, float("inf"), device=grid_batch.device)
        """(N, H, W) geodesic distance to each env's goal (``inf`` beyond a limited field)."""
        self.limited: set[int] = set()
        """Envs whose field is limited."""
        self._goals: dict[int, tuple] = {}

    def set(self, i: int, house, grid, goal: dict, limit: float | None = None) -> None:
        """Load env ``i``'s field of ``goal`` (limited to ``limit`` unless the full one is cached)."""
        field = self.fields.field(house, grid, goal, limit=limit)
        self.tensor[i] = float("inf")
        self.tensor[i, : field.shape[0], : field.shape[1]] = torch.as_tensor(field, device=self.tensor.device)
        self._goals[i] = (house, grid, goal)
        (self.limited.discard if self.fields.is_full(house, goal, field) else self.limited.add)(i)

    def load_full(self, envs=None) -> None:
        """Replace the limited fields of ``envs`` (default: all) by full ones."""
        for i in sorted(self.limited if envs is None else set(envs) & self.limited):
            self.set(i, *self._goals[i])

    def distance(self, xy):
        """(N,) field values at the agents' positions (N, 2); loads the full field of an env whose
        agent stands beyond its limited field (one host sync when any field is limited)."""
        d = self.grid_batch.lookup(self.tensor, xy[:, None])[:, 0]
        if self.limited:
            far = [i for i in torch.isinf(d).nonzero().flatten().tolist() if i in self.limited]
            if far:
                self.load_full(far)
                d = self.grid_batch.lookup(self.tensor, xy[:, None])[:, 0]
        return d
