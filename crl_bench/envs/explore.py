"""CRL-Explore-v0: reward-free exploration of houses (the pretraining environment).

**Task sheet**

- Description: the agent explores a procedurally generated house; there is no goal and no task
  reward. Representation-learning methods supply their own intrinsic reward.
- Randomizations: on every reset a random house of the split (default ``pretrain``) and a random
  navigable start pose (heading uniform in [-pi, pi)).
- Success: none (``STOP`` is a no-op; episodes end at the step limit, 500 by default).
- Metrics: ``info["tiles_visited"]``: distinct 0.1 m floor tiles visited in the episode (the CRL
  authors' coverage measure).
- Observations: ``rgb`` (N, H, W, 3) uint8.
"""

from __future__ import annotations

from mani_skill.utils.registration import register_env

from crl_bench.envs.nav_base import NavEnv


@register_env("CRL-Explore-v0", max_episode_steps=500)
class ExploreEnv(NavEnv):
    """Reward-free exploration (see the module task sheet)."""

    TASK_NAME = "explore"
    DEFAULT_SPLIT = "pretrain"
    DEFAULT_EPISODES = "random"
    HAS_GOAL = False
    SUPPORTED_REWARD_MODES = ("none", "dense")
