"""CRL-ImageNav-v0: navigate to where a goal image was taken.

**Task sheet**

- Description: reach the position from which the goal image was rendered.
- Randomizations: fixed episode sets per split (``tasks/imagenav/<split>.json``): house, start
  pose, goal position and goal heading. The heading is drawn by the episode generator from the
  episode's own seed (habitat used Python's process-dependent ``hash``); the goal image is rendered
  at the goal pose on reset, so it is identical on every machine.
- Success: STOP called with geodesic distance to the goal position < 1.0 m (the CRL authors').
- Metrics: ``success``, ``spl``, ``softspl``, ``distance_to_goal``.
- Observations: ``rgb`` and ``imagegoal``, both (N, H, W, 3) uint8.
- Reward (dense): decrease in geodesic distance to the goal, +2.5 on success, -0.001 per step
  (the slack of habitat-baselines' ImageNav configs (``imagenav_distance``); PointNav keeps -0.01).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.registration import register_env

from crl_bench.envs.nav_base import NavEnv
from crl_bench.tasks.pointnav import point_goal_cells, random_point_goal


@register_env("CRL-ImageNav-v0", max_episode_steps=500)
class ImageNavEnv(NavEnv):
    """Image-goal navigation (see the module task sheet)."""

    TASK_NAME = "imagenav"
    GOAL_KEY = "imagegoal"
    TASK_STATE = ("goal_image",)
    TABLE_ORDER = 0
    SUCCESS_DISTANCE = 1.0
    SLACK_REWARD = -1e-3
    EPISODE_DISTANCE_RANGE = (1.5, 15.0)

    @classmethod
    def sample_goal(cls, house, grid, rng):
        return {**random_point_goal(grid, rng), "heading": round(float(rng.uniform(-np.pi, np.pi)), 4)}

    @classmethod
    def goal_cells(cls, house, grid, goal):
        return point_goal_cells(grid, goal)

    @classmethod
    def goal_space(cls, image_size):
        """The RGB view rendered at the goal, the size of the agent's view."""
        return {cls.GOAL_KEY: gym.spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)}

    def _init_goals(self, env_idx, episodes):
        s = self.image_size
        if not hasattr(self, "goal_image") or self.goal_image.shape[0] != self.num_envs:
            self.goal_image = torch.zeros(self.num_envs, s, s, 3, dtype=torch.uint8, device=self.device)
        pos = self.agent_pos.clone()
        heading = self.agent_heading.clone()
        pos[env_idx] = torch.tensor([e.goal["position"] for e in episodes], device=self.device, dtype=torch.float32)
        heading[env_idx] = torch.tensor([e.goal["heading"] for e in episodes], device=self.device,
                                        dtype=torch.float32)
        self._update_camera(self.camera_pose(pos, heading, torch.zeros_like(heading)))
        self.goal_image[env_idx] = self.render_rgb()[env_idx]

    def _task_obs(self):
        return {"imagegoal": self.goal_image.clone()}
