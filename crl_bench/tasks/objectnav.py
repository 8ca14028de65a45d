"""CRL-ObjectNav-v0: find an instance of a named object category.

**Task sheet**

- Description: navigate to any instance of the goal category and call STOP near it.
- Randomizations: fixed episode sets per split (``tasks/objectnav/<split>.json``): house, start
  pose, goal category (one present in the house with reachable view points).
- Success: STOP called within 0.1 m of a view point. View points (habitat-lab issue 345) are the
  navigable cells within 1.0 m of an instance's footprint from which the instance is in line of
  sight (no wall between; furniture is ignored for visibility).
- Metrics: ``success``, ``spl``, ``softspl``, ``distance_to_goal`` (geodesic distance to the
  nearest view point of any instance).
- Observations: ``rgb`` (N, H, W, 3) uint8; ``objectgoal`` (N, 1) int64, an index into
  :data:`crl_bench.scenes.furniture.CATEGORIES`.
- Reward (dense): decrease in geodesic distance to the goal, +2.5 on success, -0.001 per step
  (the slack of habitat-baselines' ObjectNav DD-PPO configs (e.g. ``ddppo_objectnav.yaml``); PointNav keeps -0.01).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import register_env

from crl_bench.envs.nav_base import NavEnv
from crl_bench.scenes.furniture import CATEGORIES

VIEW_POINT_RADIUS = 1.0
"""View points are navigable cells within this distance (m) of an instance's footprint."""


def view_point_cells(house, grid, category: str) -> np.ndarray:
    """Cells (K, 2) from which an instance of ``category`` is within 1 m and in line of sight."""
    key = ("view_points", category, grid.resolution, grid.nav.shape, int(grid.nav.sum()))
    if key not in house.cache:
        house.cache[key] = _view_points(house, grid, category)
    return house.cache[key]


def _view_points(house, grid, category: str) -> np.ndarray:
    cells = np.argwhere(grid.nav)
    centres = grid.to_world(cells)
    keep = np.zeros(len(cells), dtype=bool)
    for obj in house.objects:
        if obj.category == category:
            keep |= view_mask(house, grid, obj, centres, skip=keep)
    return cells[keep]


def view_mask(house, grid, obj, centres: np.ndarray, skip: np.ndarray | None = None) -> np.ndarray:
    """Bool (K,): which points ``centres`` (K, 2) are within :data:`VIEW_POINT_RADIUS` of the
    instance ``obj``'s footprint with no wall between (``skip``: points not to test, left False)."""
    (ox, oy), (ex, ey) = obj.position, obj.half_extent
    nearest = np.stack([np.clip(centres[:, 0], ox - ex, ox + ex), np.clip(centres[:, 1], oy - ey, oy + ey)], 1)
    close = np.linalg.norm(centres - nearest, axis=1) <= VIEW_POINT_RADIUS
    idx = np.nonzero(close if skip is None else close & ~skip)[0]
    out = np.zeros(len(centres), dtype=bool)
    if len(idx) == 0:
        return out
    ts = np.linspace(0.0, 1.0, 16)[None, :, None]
    pts = centres[idx, None, :] + ts * (nearest[idx, None, :] - centres[idx, None, :])
    c = grid.to_cell(pts)
    out[idx[house.wall_free[c[..., 0], c[..., 1]].all(axis=1)]] = True
    return out


@register_env("CRL-ObjectNav-v0", max_episode_steps=500)
class ObjectNavEnv(NavEnv):
    """Object-goal navigation (see the module task sheet)."""

    TASK_NAME = "objectnav"
    GOAL_KEY = "objectgoal"
    TASK_STATE = ("goal_category",)
    TABLE_ORDER = 1
    SUCCESS_DISTANCE = 0.1
    SLACK_REWARD = -1e-3
    EPISODE_DISTANCE_RANGE = (1.0, 15.0)

    @classmethod
    def sample_goal(cls, house, grid, rng):
        key = ("goal_categories", grid.resolution, grid.nav.shape, int(grid.nav.sum()))
        if key not in house.cache:
            house.cache[key] = [c for c in house.categories() if len(view_point_cells(house, grid, c)) > 0]
        present = house.cache[key]
        if not present:
            return None
        return {"category": present[int(rng.integers(len(present)))]}

    @classmethod
    def goal_cells(cls, house, grid, goal):
        return view_point_cells(house, grid, goal["category"])

    @classmethod
    def goal_space(cls, image_size):
        """The goal category's index into :data:`crl_bench.scenes.furniture.CATEGORIES`."""
        return {cls.GOAL_KEY: gym.spaces.Box(0, len(CATEGORIES) - 1, (1,), np.int64)}

    def _init_goals(self, env_idx, episodes):
        if not hasattr(self, "goal_category") or self.goal_category.shape[0] != self.num_envs:
            self.goal_category = torch.zeros(self.num_envs, 1, dtype=torch.long, device=self.device)
        self.goal_category[env_idx, 0] = torch.tensor([CATEGORIES.index(e.goal["category"]) for e in episodes],
                                                      device=self.device)

    def _task_obs(self):
        return {"objectgoal": self.goal_category.clone()}
