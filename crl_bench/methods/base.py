"""The interface every pretraining method implements, and the SimCLR learner most of them share.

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

from crl_bench.augment import SimCLRAugment, SimCLRAugmentConfig
from crl_bench.augment import to_float_chw as augment_to_float_chw
from crl_bench.models.encoders import Encoder, ProjectionHead, make_encoder
from crl_bench.profiles import PretrainConfig
from crl_bench.rl import distributed
from crl_bench.rl.ppo_math import info_nce


def to_float_chw(frames: torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W, 3) frames -> float (B, 3, H, W) in [0, 1] (leading dims flattened)."""
    if frames.dtype != torch.uint8 or frames.shape[-1] != 3:
        raise ValueError(f"expected uint8 frames (..., H, W, 3), got {tuple(frames.shape)} {frames.dtype}")
    return augment_to_float_chw(frames.reshape(-1, *frames.shape[-3:]))


class Method:
    """Base class of the pretraining methods (registered in :data:`crl_bench.methods.METHODS`)."""

    name: ClassVar[str] = "base"
    uses_policy: ClassVar[bool] = True
    """False: the trainer explores with uniformly random actions and never updates a policy."""
    kind: ClassVar[str] = "explore"
    """explore (pretrains by exploring), weights (loads given weights), downstream (a task agent)."""
    reward_per_frame: ClassVar[bool] = False
    """True: :meth:`intrinsic_reward` depends only on each frame and on weights that stay fixed
    during a rollout, so the trainer computes it once for the whole rollout (large batches)
    instead of step by step. False (e.g. counts, which count visits as they happen): per step."""

    def __init__(self, cfg: PretrainConfig, device: torch.device):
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
            return to_float_chw(flat[idx].to(self.device))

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


def crl_reward(z1: torch.Tensor, z2: torch.Tensor, offset: float = 1.0) -> torch.Tensor:
    """The CRL reward on given projections: ``offset - z1 . z2`` (projections are L2-normalised;
    the paper adds 1, the authors' code 1.2)."""
    return offset - (z1 * z2).sum(dim=-1)


class SimCLRLearner(nn.Module):
    """Encoder + 2-layer projection head trained with InfoNCE on two augmented views."""

    def __init__(self, cfg: PretrainConfig, device: torch.device, generator: torch.Generator):
        super().__init__()
        self.cfg = cfg
        self.encoder = make_encoder(cfg.encoder, cfg.image_size)
        self.head = ProjectionHead(self.encoder.feature_dim, cfg.projection_hidden, cfg.projection_dim)
        self.augment = SimCLRAugment(SimCLRAugmentConfig(), out_size=cfg.image_size)
        self.generator = generator
        self.to(device)
        self.optimizer = torch.optim.Adam(list(self.encoder.parameters()) + list(self.head.parameters()),
                                          lr=cfg.rep_lr)

    def embed_views(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Projections (z1, z2) of two augmented views of float images (B, 3, H, W)."""
        v1 = self.augment(x, generator=self.generator)
        v2 = self.augment(x, generator=self.generator)
        return self.head(self.encoder(v1)), self.head(self.encoder(v2))

    @torch.no_grad()
    def view_dissimilarity(self, x: torch.Tensor, pairs: int = 1) -> torch.Tensor:
        """CRL's reward per image: ``crl_reward_offset - sim(z1, z2)`` (the InfoNCE numerator only),
        averaged over ``pairs`` independent pairs of augmented views."""
        total = crl_reward(*self.embed_views(x), offset=self.cfg.crl_reward_offset)
        for _ in range(pairs - 1):
            total = total + crl_reward(*self.embed_views(x), offset=self.cfg.crl_reward_offset)
        return total / pairs

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        """InfoNCE over the batch."""
        z1, z2 = self.embed_views(x)
        return info_nce(z1, z2, self.cfg.temperature)

    def fit(self, method: Method, frames: torch.Tensor) -> float:
        """``rep_updates`` InfoNCE steps on batches drawn from ``frames``; mean loss."""
        self.train()
        draw = method.batch_sampler(frames, self.cfg.rep_batch_size)
        return fit_steps(self.optimizer, lambda: self.loss(draw()), self.cfg.rep_updates)
