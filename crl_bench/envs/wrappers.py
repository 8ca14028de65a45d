"""Wrappers that let ManiSkill's and Gymnasium's own tools run on the crl-bench tasks.

- :func:`make_cpu_env`: one env as a plain gymnasium env (numpy, unbatched: ManiSkill's
  ``CPUGymWrapper``) that gymnasium can re-make from its spec, so ``gymnasium.utils.env_checker.
  check_env`` runs on it (ManiSkill's own time-limit and CPU wrappers do not record their
  constructor arguments, so ``env.spec`` raises for any ManiSkill env made by ``gym.make``).
- :class:`RecordEpisode`: ManiSkill's ``RecordEpisode`` (videos of ``env.render()``, trajectories
  with env states) taking a ``Discrete`` space's scalar actions as well as batched ones (the stock
  wrapper appends batched actions only).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper
from mani_skill.utils.wrappers.record import RecordEpisode as _ManiSkillRecordEpisode

from crl_bench.registry import task_id


class CPUEnv(CPUGymWrapper, gym.utils.RecordConstructorArgs):
    """ManiSkill's ``CPUGymWrapper`` (numpy observations, unbatched) recorded in the env's spec."""

    def __init__(self, env: gym.Env, ignore_terminations: bool = False, record_metrics: bool = False):
        gym.utils.RecordConstructorArgs.__init__(self, ignore_terminations=ignore_terminations,
                                                 record_metrics=record_metrics)
        CPUGymWrapper.__init__(self, env, ignore_terminations=ignore_terminations, record_metrics=record_metrics)


def make_cpu_env(task: str, max_episode_steps: int = 500, **kwargs) -> gym.Env:
    """One env of ``task`` (short name or gym id) as a plain gymnasium env: ``CPUEnv`` in
    gymnasium's ``TimeLimit`` (both re-makeable from ``env.spec``). ``kwargs`` go to ``gym.make``."""
    base = gym.make(task_id(task), **kwargs).unwrapped
    return gym.wrappers.TimeLimit(CPUEnv(base), max_episode_steps=max_episode_steps)


class RecordEpisode(_ManiSkillRecordEpisode):
    """ManiSkill's ``RecordEpisode``; a scalar action (what ``Discrete.sample()`` returns) is passed
    on as a batch of one."""

    def step(self, action):
        if not torch.is_tensor(action):
            action = np.asarray(action).reshape(self.base_env.num_envs)
        return super().step(action)
