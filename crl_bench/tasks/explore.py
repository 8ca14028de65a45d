"""CRL-Explore-v0: reward-free exploration of houses (the pretraining environment).

**Task sheet**

- Description: the agent explores a procedurally generated house; there is no goal. Pretraining
  methods supply their own intrinsic reward; as a downstream task (``crl-bench run --task
  explore``) the dense reward is coverage: 0.1 per endpoint tile visited for the first time.
- Randomizations: on every reset a random house of the split (default ``pretrain``) and a random
  navigable start pose (heading uniform in [-pi, pi)); ``episodes="fixed"`` replays the committed
  start poses of ``tasks/explore/<split>.json`` (train, val, test).
- Success: none. ``STOP`` is a no-op and episodes end at the step limit (500 by default); with
  ``stop_ends_episode=True`` (what pretraining uses, as the CRL authors pretrain inside PointNav)
  STOP ends the episode (``info["fail"]``, ManiSkill's termination flag).
- Metrics: the coverage of :mod:`crl_bench.envs.coverage` (every task reports it):
  ``info["endpoint_tiles"]``, distinct 0.1 m tiles of the step end points (the CRL authors'
  measure, which counts unblocked forward moves more than new places); ``swept_cells_1m`` /
  ``swept_cells_0p5m`` (floor cells the path crossed) and ``swept_share_1m``; ``seen_area`` (m²) and
  ``seen_share`` (navigable floor in view within 3.2 m: Active Neural SLAM's coverage);
  ``rooms_entered`` / ``rooms_share``; ``categories_seen``. Also ``info["blocked"]`` (the last
  forward move hit something) and ``info["pitch_at_limit"]`` (diagnostics of every task).
- Observations: ``rgb`` (N, H, W, 3) uint8.
"""

from __future__ import annotations

import torch
from mani_skill.utils.registration import register_env

from crl_bench.envs.nav_base import NavEnv
from crl_bench.metrics import COVERAGE_METRICS

COVERAGE_REWARD = 0.1
"""Downstream reward per newly visited endpoint tile (an unblocked 0.25 m forward move ends on a new
0.1 m tile unless it ends within 5 cm of an earlier end point)."""


@register_env("CRL-Explore-v0", max_episode_steps=500)
class ExploreEnv(NavEnv):
    """Reward-free exploration (see the module task sheet)."""

    TASK_NAME = "explore"
    METRICS = COVERAGE_METRICS
    TASK_STATE = ("prev_tiles",)
    TABLE_ORDER = 3
    DEFAULT_SPLIT = "pretrain"
    DEFAULT_EPISODES = "random"
    HAS_GOAL = False
    SUPPORTED_REWARD_MODES = ("dense", "none")

    def __init__(self, *args, stop_ends_episode: bool = False, **kwargs):
        super().__init__(*args, **kwargs)
        self.stop_ends_episode = bool(stop_ends_episode)

    def evaluate(self) -> dict:
        info = super().evaluate()
        if self.stop_ends_episode:
            info["fail"] = self.called_stop.clone()
        return info

    @classmethod
    def sample_goal(cls, house, grid, rng):
        return {}

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        super()._initialize_episode(env_idx, options)
        if not hasattr(self, "prev_tiles") or self.prev_tiles.shape[0] != self.num_envs:
            self.prev_tiles = torch.zeros(self.num_envs, device=self.device)
        self.prev_tiles[env_idx] = self.coverage.visited[env_idx].flatten(1).sum(dim=1).float()

    def compute_dense_reward(self, obs, action, info: dict):
        """Coverage: :data:`COVERAGE_REWARD` per endpoint tile visited for the first time this step."""
        tiles = info["endpoint_tiles"].float()
        reward = COVERAGE_REWARD * (tiles - self.prev_tiles)
        self.prev_tiles = tiles.clone()
        return reward
