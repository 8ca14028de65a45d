"""``crl``: Curious Representation Learning (Du, Gan, Isola 2021).

The policy is rewarded by the contrastive loss its data causes, the numerator only:
``r = 1 - sim(z1, z2)`` for two augmented views of the frame it reaches (the full InfoNCE would
be maximised by standing still), normalised by the trainer by the running std of the discounted
intrinsic return. The SimCLR model is trained on the rollout after each PPO update.
"""

from __future__ import annotations

from crl_bench.methods.base import Method, SimCLRLearner, crl_reward, to_float_chw  # noqa: F401


class CRL(Method):
    """PPO on the contrastive numerator reward; SimCLR on the collected frames."""

    name = "crl"

    def __init__(self, cfg, device):
        super().__init__(cfg, device)
        self.simclr = SimCLRLearner(cfg, device, self.generator)

    reward_per_frame = True  # the representation only changes after the rollout

    def intrinsic_reward(self, frames, dones):
        self.simclr.eval()
        return self.simclr.view_dissimilarity(to_float_chw(frames.to(self.device)))

    def update(self, frames, dones):
        return {"contrastive_loss": self.simclr.fit(self, frames)}

    def export_encoder(self):
        return self.simclr.encoder

    def modules(self):
        return {"simclr": self.simclr}

    def optimizers(self):
        return {"simclr": self.simclr.optimizer}


class RandomExploration(CRL):
    """Uniformly random actions; SimCLR on the collected frames (CRL's model, never asked for a reward)."""

    name = "random"
    uses_policy = False
