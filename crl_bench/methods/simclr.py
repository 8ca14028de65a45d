"""SimCLR, the representation learner most methods share, and CRL's reward on its projections.

:class:`SimCLRLearner` is an encoder and a 2-layer projection head trained with InfoNCE
(:func:`info_nce`, Chen et al. 2020's NT-Xent) on two augmented views of each frame;
:func:`crl_reward` is the CRL reward on two views' projections (the InfoNCE numerator only).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from crl_bench.augment import SimCLRAugment, SimCLRAugmentConfig
from crl_bench.methods.base import Method, fit_steps
from crl_bench.models.encoders import ProjectionHead, make_encoder


def info_nce(z1: torch.Tensor, z2: torch.Tensor, temperature: float = 0.07) -> torch.Tensor:
    """NT-Xent (SimCLR) loss over ``2B`` views; ``z1[i]`` and ``z2[i]`` are the positive pair.

    ``z1``, ``z2``: ``(B, D)`` embeddings; they are L2-normalised here (a no-op for the already
    normalised output of :class:`crl_bench.models.encoders.ProjectionHead`). With
    ``z = cat(z1, z2)`` and ``s_ij = z_i . z_j / temperature``, the loss is the mean over all
    ``2B`` anchors of ``-log(exp(s_{i,p(i)}) / sum_{j != i} exp(s_ij))`` where ``p(i)`` is the
    other view of the same sample; every other view in the batch is a negative.
    """
    if z1.ndim != 2 or z1.shape != z2.shape:
        raise ValueError(f"z1 and z2 must both be (B, D); got {tuple(z1.shape)} and {tuple(z2.shape)}")
    b = z1.shape[0]
    if b < 1:
        raise ValueError("info_nce needs a batch of at least one pair")
    z = F.normalize(torch.cat([z1, z2], dim=0), dim=1)
    logits = z @ z.t() / temperature
    self_mask = torch.eye(2 * b, dtype=torch.bool, device=z.device)
    logits = logits.masked_fill(self_mask, float("-inf"))
    targets = torch.cat([torch.arange(b, 2 * b), torch.arange(0, b)]).to(z.device)
    return F.cross_entropy(logits, targets)


def crl_reward(z1: torch.Tensor, z2: torch.Tensor, offset: float = 1.0) -> torch.Tensor:
    """The CRL reward on given projections: ``offset - z1 . z2`` (projections are L2-normalised;
    the paper adds 1, the authors' code 1.2)."""
    return offset - (z1 * z2).sum(dim=-1)


class SimCLRLearner(nn.Module):
    """Encoder + 2-layer projection head trained with InfoNCE on two augmented views."""

    def __init__(self, cfg, device: torch.device, generator: torch.Generator):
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
