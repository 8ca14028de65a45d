"""The interface every pretraining method implements, and the helpers they share (batches, fit steps).

A method sees the frames the exploration policy collects. Per env step it may give an intrinsic
reward for the frame the agent arrived at (:meth:`Method.intrinsic_reward`, raw; the trainer
normalises it by the running std of the discounted intrinsic return); after each PPO update it
trains its representation on the rollout's frames (:meth:`Method.update`); at the end it exports
one encoder (:meth:`Method.export_encoder`) in the common checkpoint format.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import nn

from crl_bench.augment import frames_to_float_chw
from crl_bench.models.encoders import Encoder
from crl_bench.rl import distributed

METHODS: dict[str, type[Method]] = {}
"""Registered pretraining methods by name (:func:`register_method`; ``crl_bench.methods`` imports the
built-in ones, each from its file)."""


def register_method(cls: type[Method]) -> type[Method]:
    """Class decorator: register a :class:`Method` subclass under its ``name`` (a new method is one
    file with such a class; ValueError for a name taken by another class)."""
    if cls.name in METHODS and METHODS[cls.name] is not cls:
        raise ValueError(f"method name {cls.name!r} is taken by {METHODS[cls.name].__qualname__}")
    METHODS[cls.name] = cls
    return cls


class Method:
    """Base class of the pretraining methods (registered in :data:`METHODS` by :func:`register_method`)."""

    name: ClassVar[str] = "base"
    uses_policy: ClassVar[bool] = True
    """False: the trainer explores with uniformly random actions and never updates a policy."""
    kind: ClassVar[str] = "explore"
    """explore (pretrains by exploring), weights (loads given weights), downstream (a task agent)."""
    reward_per_frame: ClassVar[bool] = False
    """True: :meth:`intrinsic_reward` depends only on each frame and on weights that stay fixed
    during a rollout, so the trainer computes it once for the whole rollout (large batches)
    instead of step by step. False (e.g. counts, which count visits as they happen): per step."""

    def __init__(self, cfg, device: torch.device):
        """``cfg``: the run's :class:`crl_bench.profiles.PretrainConfig` (not imported here: the config
        composes the methods' own settings, e.g. :class:`crl_bench.methods.counts.CountsSettings`)."""
        self.cfg = cfg
        self.device = device
        self.generator = torch.Generator(device="cpu").manual_seed(cfg.seed + 1)

    def intrinsic_reward(self, frames: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
        """Raw intrinsic reward (N,) for arriving at ``frames`` (uint8 (N, H, W, 3))."""
        return torch.zeros(frames.shape[0], device=frames.device)

    def update(self, frames: torch.Tensor, dones: torch.Tensor) -> dict[str, float]:
        """Train the representation on a rollout's frames (T, N, H, W, 3) uint8; return losses."""
        return {}

    def export_encoder(self) -> Encoder:
        """The representation encoder that downstream tasks load frozen."""
        raise NotImplementedError

    def modules(self) -> dict[str, nn.Module]:
        """Everything with weights, for checkpoints."""
        return {}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Every optimiser, for checkpoints."""
        return {}

    def extra_state(self) -> dict:
        """Non-module state (counts tables, running statistics) for checkpoints."""
        return {}

    def load_extra_state(self, state: dict) -> None:
        """Restore :meth:`extra_state`."""

    def batch_sampler(self, frames: torch.Tensor, n: int):
        """A function drawing one training batch (float (B, 3, H, W) on the device) from a rollout's
        frames (..., H, W, 3) per call, as ``cfg.rep_sampling`` says: ``disjoint`` batches of a
        shuffled rollout (a new shuffle when too few frames are left), or draws with replacement."""
        flat = frames.reshape(-1, *frames.shape[-3:])
        n = min(n, flat.shape[0])
        left = torch.empty(0, dtype=torch.long)  # disjoint: the shuffled indices not drawn yet

        def draw() -> torch.Tensor:
            nonlocal left
            if self.cfg.rep_sampling == "replacement":
                idx = torch.randint(0, flat.shape[0], (n,), generator=self.generator)
            else:
                if len(left) < n:
                    left = torch.randperm(flat.shape[0], generator=self.generator)
                idx, left = left[:n], left[n:]
            return frames_to_float_chw(flat[idx].to(self.device))

        return draw


def fit_steps(optimizer: torch.optim.Optimizer, loss_fn, steps: int, after_step=None) -> float:
    """``steps`` gradient steps on ``loss_fn()`` (which draws its own batch); the mean loss.

    Under ``torchrun`` the gradients are averaged over the workers before each step (DD-PPO).
    """
    losses = []
    for _ in range(steps):
        loss = loss_fn()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        distributed.average_gradients(distributed.optimizer_params(optimizer))
        optimizer.step()
        if after_step is not None:
            after_step()
        losses.append(float(loss.detach()))
    return sum(losses) / len(losses)
