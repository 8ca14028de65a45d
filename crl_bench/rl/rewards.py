"""Where a rollout's rewards come from: the trainer's pluggable reward source.

- :class:`EnvReward`: the task's own reward, step by step (downstream training; the random explorers,
  whose policy-free rollouts are never trained on).
- :class:`StepIntrinsic`: a method's intrinsic reward for each step's arrived frame, computed as the
  step happens (counts, which count visits as they happen), scaled after the rollout.
- :class:`RolloutIntrinsic`: a method's intrinsic reward computed once for the whole rollout, in
  parts on the representation lane as the rollout fills (crl, atc, rnd: their reward depends only
  on the frame and on weights that stay fixed during a rollout), scaled after it.

The intrinsic sources scale their raw rewards with :class:`IntrinsicScale` (``reward_norm``: the
running statistics of :class:`crl_bench.rl.ppo_math.IntrinsicRewardScaler`; ``reward_shuffle``:
permuted over the rollout, an ablation control). The trainer calls :meth:`begin` before a rollout,
:meth:`step` after each env step (what the storage gets now), :meth:`after_insert` once the step is
stored, and :meth:`finish` after the rollout (rewards written into the storage).
"""

from __future__ import annotations

import math
import time
from typing import Protocol

import torch

from crl_bench.rl.lane import RepresentationLane
from crl_bench.rl.ppo_math import IntrinsicRewardScaler
from crl_bench.rl.storage import RolloutStorage

REWARD_PARTS = 4
"""A rollout's per-rollout intrinsic rewards are computed in this many parts (:func:`part_steps`)."""


class RewardSource(Protocol):
    """The interface the trainer drives (module docstring)."""

    needs_arrived: bool
    """:meth:`step` reads the frames the step arrived at."""
    keeps_finals: bool
    """The rollout's final frames (of episodes that ended) must be kept for :meth:`after_insert`."""

    def begin(self, lane: RepresentationLane) -> None: ...

    def step(self, arrived: torch.Tensor | None, env_reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor: ...

    def after_insert(self, step: int, storage: RolloutStorage, finals: list) -> None: ...

    def finish(self, storage: RolloutStorage, generator: torch.Generator) -> tuple[list[float], float, float]:
        """Write the rollout's rewards into ``storage``; (per-step mean raw rewards, seconds spent
        computing them on the lane, seconds waited for the lane)."""


def arrived_frames(storage: RolloutStorage, finals: list, start: int = 0, stop: int | None = None) -> torch.Tensor:
    """(stop - start, N, H, W, 3), a copy: the frame each step of ``[start, stop)`` arrived at (an
    episode's final frame where it ended; ``finals``: ``(step, done mask, final frames)``)."""
    stop = storage.num_steps if stop is None else stop
    frames = storage.arrived_obs["rgb"][start:stop].clone()
    for step, done, final in finals:
        if start <= step < stop:
            frames[step - start][done.to(frames.device)] = final.to(frames.device)
    return frames


class IntrinsicScale:
    """Raw intrinsic rewards (T, N) -> the rewards PPO trains on: divided by a running statistic
    (``scaler``; None: raw), then, with ``shuffle``, permuted over the rollout (the trainer's generator)."""

    def __init__(self, scaler: IntrinsicRewardScaler | None, shuffle: bool = False):
        self.scaler, self.shuffle = scaler, shuffle

    def write(self, storage: RolloutStorage, raw: torch.Tensor, generator: torch.Generator) -> None:
        """Scale ``raw`` into ``storage.rewards``."""
        r = self.scaler(raw, storage.dones.cpu()) if self.scaler is not None else raw
        if self.shuffle:
            r = r.reshape(-1)[torch.randperm(r.numel(), generator=generator)].reshape(r.shape)
        storage.rewards[:] = r.to(storage.rewards.device, storage.rewards.dtype).reshape(storage.rewards.shape)


class EnvReward:
    """The task's reward, as the env gives it."""

    needs_arrived = keeps_finals = False

    def __init__(self):
        self.means: list[float] = []

    def begin(self, lane: RepresentationLane) -> None:
        self.means = []

    def step(self, arrived, env_reward, done):
        self.means.append(float(env_reward.mean()))
        return env_reward

    def after_insert(self, step, storage, finals) -> None:
        pass

    def finish(self, storage, generator):
        return self.means, 0.0, 0.0


class StepIntrinsic:
    """``method.intrinsic_reward`` of each step's arrived frames, as the step happens; scaled after
    the rollout (the storage holds zeros until then)."""

    needs_arrived, keeps_finals = True, False

    def __init__(self, method, scale: IntrinsicScale):
        self.method, self.scale = method, scale
        self.raw: list[torch.Tensor] = []

    def begin(self, lane: RepresentationLane) -> None:
        self.raw = []

    def step(self, arrived, env_reward, done):
        self.raw.append(self.method.intrinsic_reward(arrived, done).float().cpu())
        return torch.zeros_like(env_reward)

    def after_insert(self, step, storage, finals) -> None:
        pass

    def finish(self, storage, generator):
        raw = torch.stack(self.raw)
        self.scale.write(storage, raw, generator)
        return raw.mean(dim=1).tolist(), 0.0, 0.0


def part_steps(rollout_steps: int, num_envs: int, batch_size: int) -> int:
    """Steps per part of a rollout whose intrinsic rewards are computed together: a quarter of the
    rollout (so the lane starts on the first parts while the rest is collected), and at most
    ``4 * batch_size`` frames (memory)."""
    most = max(1, max(num_envs, 4 * batch_size) // num_envs)
    return max(1, min(math.ceil(rollout_steps / REWARD_PARTS), most))


class RolloutIntrinsic:
    """``method.intrinsic_reward`` of the rollout's arrived frames, in parts of :func:`part_steps`
    steps submitted to the representation lane as they fill (so they see the representation the
    previous update trained); scaled once all are in."""

    needs_arrived, keeps_finals = False, True

    def __init__(self, method, scale: IntrinsicScale, steps_per_part: int):
        self.method, self.scale, self.steps_per_part = method, scale, steps_per_part
        self.lane: RepresentationLane | None = None
        self.parts: list = []
        self.start = 0

    def begin(self, lane: RepresentationLane) -> None:
        self.lane, self.parts, self.start = lane, [], 0

    def step(self, arrived, env_reward, done):
        return torch.zeros_like(env_reward)

    def after_insert(self, step, storage, finals) -> None:
        if step + 1 - self.start == self.steps_per_part or step + 1 == storage.num_steps:
            part = (arrived_frames(storage, finals, self.start, step + 1), storage.dones[self.start: step + 1].clone())
            self.parts.append(self.lane.submit(self._raw, *part))
            self.start = step + 1

    @torch.no_grad()
    def _raw(self, frames: torch.Tensor, dones: torch.Tensor) -> tuple[torch.Tensor, float]:
        """Raw rewards (S, N) of S steps' arrived frames (S, N, H, W, 3), and the seconds they took."""
        t = time.perf_counter()
        steps, n = frames.shape[:2]
        raw = self.method.intrinsic_reward(frames.reshape(steps * n, *frames.shape[2:]), dones.reshape(-1))
        return raw.float().cpu().reshape(steps, n), time.perf_counter() - t

    def finish(self, storage, generator):
        t = time.perf_counter()
        done = [p.result() for p in self.parts]
        wait_s = time.perf_counter() - t
        raw = torch.cat([r for r, _ in done])
        self.scale.write(storage, raw, generator)
        return raw.mean(dim=1).tolist(), sum(seconds for _, seconds in done), wait_s
