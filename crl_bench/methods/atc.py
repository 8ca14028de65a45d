"""``atc``: Augmented Temporal Contrast (Stooke et al. 2021) on the CRL policy's data.

Exploration is CRL's (the policy is rewarded by the contrastive numerator of a SimCLR model
trained alongside). The exported representation is trained with ATC instead: an anchor frame at
step t and a positive k steps later in the same episode (never across an episode boundary), both
randomly shifted (pad 4); the anchor goes through the online encoder, a linear compressor and a
residual MLP, the positive through a momentum (EMA, tau) copy of encoder and compressor, and a
bilinear product ``W`` scores every anchor against every positive (InfoNCE over the batch).
(The CRL authors' ATC had neither momentum encoder nor temporal offset.)
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from crl_bench.augment import RandomShift, frames_to_float_chw
from crl_bench.methods.base import fit_steps, register_method
from crl_bench.methods.crl import CRL
from crl_bench.models.encoders import make_encoder


@dataclass(frozen=True)
class ATCSettings:
    """The ``atc`` method's fields of :class:`crl_bench.profiles.PretrainConfig` (Stooke et al. 2021)."""

    atc_k: int = 3
    """ATC temporal offset: the positive is k steps later in the same episode."""
    atc_tau: float = 0.01
    """ATC momentum (EMA) rate of the target encoder."""
    atc_lr: float = 1e-3
    """ATC learning rate."""


def temporal_pairs(dones: torch.Tensor, k: int) -> torch.Tensor:
    """Index pairs (P, 3) of (t, env, t + k) with no episode end in steps t .. t+k-1.

    ``dones[t, n]`` marks that the episode of env n ended after step t (so frame t+1 belongs to
    a new episode).
    """
    T, N = dones.shape
    if T <= k:
        return torch.zeros(0, 3, dtype=torch.long)
    d = dones.bool().to(torch.int64)
    csum = torch.cat([torch.zeros(1, N, dtype=torch.int64), d.cumsum(0)])  # csum[t] = ends before t
    crossed = csum[k:T] - csum[0:T - k]  # ends among steps t .. t+k-1
    t, n = torch.nonzero(crossed == 0, as_tuple=True)
    return torch.stack([t, n, t + k], dim=1)


class ATCModel(nn.Module):
    """Online encoder + compressor + residual predictor, momentum target, bilinear contrast."""

    def __init__(self, encoder_name: str, image_size: int, latent: int = 128, hidden: int = 512):
        super().__init__()
        self.encoder = make_encoder(encoder_name, image_size)
        self.compressor = nn.Linear(self.encoder.feature_dim, latent)
        self.residual = nn.Sequential(nn.Linear(latent, hidden), nn.ReLU(), nn.Linear(hidden, latent))
        self.W = nn.Parameter(torch.eye(latent) + 0.01 * torch.randn(latent, latent))
        self.target_encoder = copy.deepcopy(self.encoder)
        self.target_compressor = copy.deepcopy(self.compressor)
        for p in list(self.target_encoder.parameters()) + list(self.target_compressor.parameters()):
            p.requires_grad_(False)

    def online_parameters(self):
        return [p for n, p in self.named_parameters() if not n.startswith("target_")]

    def loss(self, anchor: torch.Tensor, positive: torch.Tensor) -> torch.Tensor:
        z = self.compressor(self.encoder(anchor))
        z = z + self.residual(z)
        with torch.no_grad():
            zt = self.target_compressor(self.target_encoder(positive))
        logits = z @ self.W @ zt.T
        logits = logits - logits.max(dim=1, keepdim=True).values
        return F.cross_entropy(logits, torch.arange(len(z), device=z.device))

    @torch.no_grad()
    def update_target(self, tau: float) -> None:
        for online, target in ((self.encoder, self.target_encoder), (self.compressor, self.target_compressor)):
            for p, tp in zip(online.parameters(), target.parameters()):
                tp.lerp_(p, tau)
            for b, tb in zip(online.buffers(), target.buffers()):
                tb.copy_(b)


@register_method
class ATC(CRL):
    """CRL exploration (its SimCLR model and reward, inherited); ATC representation."""

    name = "atc"

    def __init__(self, cfg, device):
        super().__init__(cfg, device)
        self.atc = ATCModel(cfg.encoder, cfg.image_size).to(device)
        self.atc_opt = torch.optim.Adam(self.atc.online_parameters(), lr=cfg.atc_lr)
        self.shift = RandomShift(pad=4)

    def update(self, frames, dones):
        logs = super().update(frames, dones)
        pairs = temporal_pairs(dones.cpu(), self.cfg.atc_k)
        if len(pairs) == 0:
            return logs

        def atc_loss():
            sel = pairs[torch.randint(0, len(pairs), (min(self.cfg.rep_batch_size, len(pairs)),),
                                      generator=self.generator)]
            anchor = frames_to_float_chw(frames[sel[:, 0], sel[:, 1]].to(self.device))
            positive = frames_to_float_chw(frames[sel[:, 2], sel[:, 1]].to(self.device))
            return self.atc.loss(self.shift(anchor, generator=self.generator),
                                 self.shift(positive, generator=self.generator))

        logs["atc_loss"] = fit_steps(self.atc_opt, atc_loss, self.cfg.rep_updates,
                                     after_step=lambda: self.atc.update_target(self.cfg.atc_tau))
        return logs

    def export_encoder(self):
        return self.atc.encoder

    def modules(self):
        return {**super().modules(), "atc": self.atc}

    def optimizers(self):
        return {**super().optimizers(), "atc": self.atc_opt}
