"""The PPO trainer of a pretraining run, built from its :class:`~crl_bench.profiles.PretrainConfig`:
which reward source (:mod:`crl_bench.rl.rewards`) the method's reward takes, how it is scaled,
the diagnostics, whether the representation lane may run in a thread, and what a random agent draws.
"""

from __future__ import annotations

from pathlib import Path

import torch

from crl_bench.diagnostics import RewardColumns
from crl_bench.registry import task_info
from crl_bench.rl.ppo_math import IntrinsicRewardScaler
from crl_bench.rl.rewards import EnvReward, IntrinsicScale, RolloutIntrinsic, StepIntrinsic, part_steps
from crl_bench.rl.trainer import PPOTrainer, Pretraining


def pretraining_trainer(cfg, envs, policy, method, run_dir: Path, intrinsic: bool = True,
                        device: torch.device | None = None) -> PPOTrainer:
    """The trainer of ``method`` exploring ``envs`` with the settings ``cfg`` (a
    :class:`crl_bench.profiles.PretrainConfig`, which holds the methods' own settings; ``intrinsic``:
    rewarded by the method, as the exploring methods are; False: by the task, as the ``pointnav``
    method's agent is).

    - Reward: the method's intrinsic reward where it has a policy to train, per rollout where the
      method says its reward depends only on the frame (``reward_per_frame``), else per step; scaled
      by ``reward_norm_stat`` (``reward_norm``) and, as a control, shuffled (``reward_shuffle``).
    - Diagnostics (``diagnostics``): for the exploring methods (``intrinsic``).
    - The lane runs in a thread (``overlap_representation``) only where nothing else reads the
      representation model during a rollout: a per-rollout reward, or no policy at all.
    - A random agent never calls STOP where STOP would end an exploration episode
      (``stop_ends_episode``), so a random walker's episodes keep their full length, unless the
      method's random agent stops (``random-stop``: the CRL authors' protocol, all six actions).
    """
    scaler = IntrinsicRewardScaler(envs.num_envs, gamma=cfg.gamma, stat=cfg.reward_norm_stat)
    scale = IntrinsicScale(scaler if cfg.reward_norm else None, shuffle=cfg.reward_shuffle)
    if not intrinsic or policy is None:  # a random explorer's rollouts train no policy
        reward = EnvReward()
    elif method.reward_per_frame:
        reward = RolloutIntrinsic(method, scale, part_steps(cfg.rollout_steps, envs.num_envs, cfg.rep_batch_size))
    else:
        reward = StepIntrinsic(method, scale)
    columns = RewardColumns(cfg, method, Path(run_dir)) if cfg.diagnostics and intrinsic else None
    pre = Pretraining(method, columns=columns,
                      overlap=cfg.overlap_representation and (method.reward_per_frame or policy is None),
                      warmup_steps=cfg.rnd_init_steps)
    acts_randomly = policy is None or getattr(method, "needs_warmup", False)
    never_stop = (acts_randomly and cfg.stop_ends_episode and not getattr(method, "random_stops", False)
                  and not task_info(envs.task).has_goal)
    return PPOTrainer(cfg, envs, policy, run_dir, reward=reward, reward_scaler=scaler, pretraining=pre,
                      random_from=1 if never_stop else 0, label=f"{cfg.method} {envs.task}", device=device)
