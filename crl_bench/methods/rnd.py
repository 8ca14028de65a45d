"""``rnd``: Random Network Distillation (Burda et al. 2018).

A predictor regresses a fixed, randomly initialised target network; the intrinsic reward is the
prediction error (the trainer divides it by the running std of the discounted intrinsic return).
The target sees observations normalised by running per-pixel mean/std and clipped to [-5, 5],
the statistics initialised from random-agent steps. The representation is the predictor's
encoder. Deviation, so the exported encoder takes ordinary images: the predictor sees frames
through its encoder's own fixed normalisation instead of the running statistics.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from crl_bench.augment import frames_to_float_chw
from crl_bench.methods.base import Method, fit_steps, register_method
from crl_bench.models.encoders import make_encoder
from crl_bench.rl.ppo_math import RunningMeanStd


@dataclass(frozen=True)
class RNDSettings:
    """The ``rnd`` method's fields of :class:`crl_bench.profiles.PretrainConfig` (Burda et al. 2018)."""

    rnd_feature_dim: int = 512
    """Output size of RND's target and predictor networks."""
    rnd_init_steps: int = 128
    """Random-agent steps per env that initialise RND's observation statistics."""


@register_method
class RND(Method):
    """PPO on normalised RND prediction error; the predictor's encoder is the representation."""

    name = "rnd"

    def __init__(self, cfg, device):
        super().__init__(cfg, device)
        torch.manual_seed(cfg.seed + 23)
        d = cfg.rnd_feature_dim
        target_enc = make_encoder("small_cnn", cfg.image_size)
        self.target = nn.Sequential(target_enc, nn.Linear(target_enc.feature_dim, d)).to(device)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.encoder = make_encoder(cfg.encoder, cfg.image_size)
        self.predictor = nn.Sequential(self.encoder, nn.Linear(self.encoder.feature_dim, 512), nn.ReLU(),
                                       nn.Linear(512, d)).to(device)
        self.optimizer = torch.optim.Adam(self.predictor.parameters(), lr=cfg.rep_lr)
        self.obs_rms = RunningMeanStd(shape=(3, cfg.image_size, cfg.image_size))
        self.needs_warmup = True

    def observe_warmup(self, frames: torch.Tensor) -> None:
        """Initialise the observation statistics from random-agent frames (uint8 (..., H, W, 3))."""
        self.obs_rms.update(frames_to_float_chw(frames.cpu()))
        self.needs_warmup = False

    def _target_input(self, x: torch.Tensor) -> torch.Tensor:
        mean = self.obs_rms.mean.to(x.device, torch.float32)
        std = self.obs_rms.std.to(x.device, torch.float32)
        # back to [0, 1]-ish range for the target encoder's own (fixed) normalisation
        return (((x - mean) / (std + 1e-8)).clamp(-5.0, 5.0) + 5.0) / 10.0

    def prediction_error(self, x: torch.Tensor) -> torch.Tensor:
        """Mean squared error (B,) of the predictor on float images (B, 3, H, W)."""
        with torch.no_grad():
            tgt = self.target(self._target_input(x))
        return ((self.predictor(x) - tgt) ** 2).mean(dim=-1)

    def intrinsic_reward(self, frames, dones):
        x = frames_to_float_chw(frames.to(self.device))
        with torch.no_grad():
            err = self.prediction_error(x)
        self.obs_rms.update(x.cpu())
        return err

    def update(self, frames, dones):
        draw = self.batch_sampler(frames, self.cfg.rep_batch_size)
        loss = fit_steps(self.optimizer, lambda: self.prediction_error(draw()).mean(), self.cfg.rep_updates)
        return {"rnd_loss": loss}

    def export_encoder(self):
        return self.encoder

    def modules(self):
        return {"target": self.target, "predictor": self.predictor}

    def optimizers(self):
        return {"predictor": self.optimizer}

    def extra_state(self):
        return {"obs_rms": self.obs_rms.state_dict()}

    def load_extra_state(self, state):
        self.obs_rms.load_state_dict(state["obs_rms"])
        self.needs_warmup = False
