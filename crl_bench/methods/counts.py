"""``counts``: #Exploration with learned hash codes (Tang et al. 2017).

A feature model (a convolutional autoencoder whose code layer is pushed to binary values) is
trained on the collected frames; SimHash codes ``sign(A b(x))`` of its binarised code ``b(x)``
(``A`` Gaussian, k bits) are counted, and the bonus is ``beta / sqrt(n(code))`` with the count
including the current visit. The representation is SimCLR on the same frames. (The CRL authors'
hash model was never trained; here it is.)
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from crl_bench.augment import frames_to_float_chw
from crl_bench.methods.base import Method, fit_steps, register_method
from crl_bench.methods.simclr import SimCLRLearner


@dataclass(frozen=True)
class CountsSettings:
    """The ``counts`` method's fields of :class:`crl_bench.profiles.PretrainConfig` (Tang et al. 2017)."""

    counts_beta: float = 0.01
    """Count bonus scale beta / sqrt(n) (Tang et al. 2017)."""
    counts_bits: int = 64
    """SimHash code length k."""
    counts_code_dim: int = 64
    """Size of the learned binary code layer the SimHash projects."""


class BinaryCodeAutoencoder(nn.Module):
    """Conv encoder -> sigmoid code (noise-injected while training) -> deconv decoder of 32x32."""

    def __init__(self, code_dim: int):
        super().__init__()
        self.enc = nn.Sequential(
            nn.Conv2d(3, 32, 4, 2, 1), nn.ReLU(), nn.Conv2d(32, 64, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(64, 64, 4, 2, 1), nn.ReLU(), nn.Flatten(), nn.Linear(64 * 4 * 4, code_dim))
        self.dec = nn.Sequential(
            nn.Linear(code_dim, 64 * 4 * 4), nn.ReLU(), nn.Unflatten(1, (64, 4, 4)),
            nn.ConvTranspose2d(64, 64, 4, 2, 1), nn.ReLU(), nn.ConvTranspose2d(64, 32, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(32, 3, 4, 2, 1))

    def code(self, x32: torch.Tensor, noise: float = 0.0) -> torch.Tensor:
        pre = self.enc(x32)
        if noise > 0:
            pre = pre + noise * (torch.rand_like(pre) * 2 - 1)
        return torch.sigmoid(pre)

    def loss(self, x32: torch.Tensor, binarize_weight: float = 10.0) -> torch.Tensor:
        b = self.code(x32, noise=0.3)
        recon = self.dec(b)
        rec = F.mse_loss(torch.sigmoid(recon), x32)
        binar = torch.minimum((1 - b) ** 2, b**2).mean()
        return rec + binarize_weight * binar / b.shape[1] * 8


def count_bonus(counts: torch.Tensor, beta: float) -> torch.Tensor:
    """#Exploration's bonus ``beta / sqrt(n)`` for visit counts ``n >= 1``."""
    return beta / torch.sqrt(counts.float())


@register_method
class Counts(Method):
    """PPO on a count bonus over SimHash codes of learned binary features; SimCLR representation."""

    name = "counts"

    def __init__(self, cfg, device):
        super().__init__(cfg, device)
        self.simclr = SimCLRLearner(cfg, device, self.generator)
        self.hash_model = BinaryCodeAutoencoder(cfg.counts_code_dim).to(device)
        self.hash_opt = torch.optim.Adam(self.hash_model.parameters(), lr=1e-3)
        g = torch.Generator().manual_seed(cfg.seed + 17)
        self.projection = torch.randn(cfg.counts_bits, cfg.counts_code_dim, generator=g).to(device)
        self.table: dict[bytes, int] = {}

    @staticmethod
    def _small(x: torch.Tensor) -> torch.Tensor:
        return F.interpolate(x, size=(32, 32), mode="bilinear", align_corners=False)

    @torch.no_grad()
    def hash_codes(self, x: torch.Tensor) -> torch.Tensor:
        """SimHash bits (B, k) of float images (B, 3, H, W)."""
        b = torch.round(self.hash_model.code(self._small(x)))
        return (b @ self.projection.T) > 0

    def visit(self, codes: torch.Tensor) -> torch.Tensor:
        """Increment and return the counts (B,) of hash codes (B, k)."""
        packed = [bytes(row) for row in codes.to(torch.uint8).cpu().numpy()]
        out = []
        for key in packed:
            self.table[key] = self.table.get(key, 0) + 1
            out.append(self.table[key])
        return torch.tensor(out, device=codes.device)

    def intrinsic_reward(self, frames, dones):
        x = frames_to_float_chw(frames.to(self.device))
        return count_bonus(self.visit(self.hash_codes(x)), self.cfg.counts_beta)

    def update(self, frames, dones):
        draw = self.batch_sampler(frames, self.cfg.rep_batch_size)
        hash_loss = fit_steps(self.hash_opt, lambda: self.hash_model.loss(self._small(draw())), self.cfg.rep_updates)
        return {"contrastive_loss": self.simclr.fit(self, frames),
                "hash_loss": hash_loss, "distinct_codes": float(len(self.table))}

    def export_encoder(self):
        return self.simclr.encoder

    def modules(self):
        return {"simclr": self.simclr, "hash_model": self.hash_model}

    def optimizers(self):
        return {"simclr": self.simclr.optimizer, "hash": self.hash_opt}

    def extra_state(self):
        return {"projection": self.projection, "table": {k.hex(): v for k, v in self.table.items()}}

    def load_extra_state(self, state):
        self.projection = state["projection"].to(self.device)
        self.table = {bytes.fromhex(k): int(v) for k, v in state["table"].items()}
