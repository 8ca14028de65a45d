"""CRL-PointNav-v0: navigate to a point given in polar coordinates (GPS + compass).

**Task sheet**

- Description: reach a goal position; the agent sees RGB and the goal's polar coordinates relative
  to itself (habitat's ``pointgoal_with_gps_compass``).
- Randomizations: fixed episode sets per split (``tasks/pointnav/<split>.json``): house, start pose,
  goal position; start geodesic distance in ``EPISODE_DISTANCE_RANGE``; only reachable goals.
- Success: STOP called with geodesic distance to the goal < 0.2 m.
- Metrics: ``success``, ``spl``, ``softspl``, ``distance_to_goal`` (habitat definitions).
- Observations: ``rgb`` (N, H, W, 3) uint8; ``pointgoal_with_gps_compass`` (N, 2) float32:
  Euclidean distance (m) and angle (rad, counter-clockwise = to the left) of the goal.
- Reward (dense): decrease in geodesic distance to the goal, +2.5 on success, -0.01 per step
  (habitat's PointNav shaping).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import register_env

from crl_bench.envs.nav_base import NavEnv


def random_point_goal(grid, rng) -> dict:
    """A goal at the centre of a uniformly drawn navigable cell (PointNav and ImageNav)."""
    cells = np.argwhere(grid.nav)
    xy = grid.to_world(cells[rng.integers(len(cells))])
    return {"position": [round(float(xy[0]), 3), round(float(xy[1]), 3)]}


def point_goal_cells(grid, goal: dict) -> np.ndarray:
    """The single grid cell (1, 2) of a goal position."""
    return grid.to_cell(np.asarray(goal["position"]))[None, :]


@register_env("CRL-PointNav-v0", max_episode_steps=500)
class PointNavEnv(NavEnv):
    """Point-goal navigation (see the module task sheet)."""

    TASK_NAME = "pointnav"
    GOAL_KEY = "pointgoal_with_gps_compass"
    TASK_STATE = ("goal_position",)
    TABLE_ORDER = 2
    SUCCESS_DISTANCE = 0.2
    EPISODE_DISTANCE_RANGE = (1.5, 15.0)

    @classmethod
    def sample_goal(cls, house, grid, rng):
        return random_point_goal(grid, rng)

    @classmethod
    def goal_cells(cls, house, grid, goal):
        return point_goal_cells(grid, goal)

    @classmethod
    def goal_space(cls, image_size):
        """Distance (m, >= 0) and angle (rad, [-pi, pi]) of the goal."""
        return {cls.GOAL_KEY: gym.spaces.Box(np.array([0.0, -np.pi], np.float32), np.array([np.inf, np.pi], np.float32),
                                             dtype=np.float32)}

    def _init_goals(self, env_idx, episodes):
        if not hasattr(self, "goal_position") or self.goal_position.shape[0] != self.num_envs:
            self.goal_position = torch.zeros(self.num_envs, 2, device=self.device)
        self.goal_position[env_idx] = torch.tensor([e.goal["position"] for e in episodes],
                                                   device=self.device, dtype=torch.float32)

    def _task_obs(self):
        delta = self.goal_position - self.agent_pos
        rho = torch.linalg.norm(delta, dim=-1)
        phi = torch.atan2(delta[:, 1], delta[:, 0]) - self.agent_heading
        phi = torch.remainder(phi + np.pi, 2 * np.pi) - np.pi
        return {"pointgoal_with_gps_compass": torch.stack([rho, phi], dim=-1)}
