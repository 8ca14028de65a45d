"""``crl``: Curious Representation Learning (Du, Gan, Isola 2021), and the two random explorers.

The policy is rewarded by the contrastive loss its data causes, the numerator only:
``r = c - sim(z1, z2)`` for two augmented views of the frame it reaches (the full InfoNCE would
be maximised by standing still; ``c = crl_reward_offset``, 1 in the paper), averaged over
``crl_reward_pairs`` pairs of views (1: the paper's one pair), then normalised by the trainer
(``reward_norm_stat``). The SimCLR model is trained on the rollout after each PPO update.

``random`` and ``random-stop`` train the same SimCLR model on the frames of a random agent: the
walker never calls STOP (so its episodes keep their length, the fair comparison of exploration),
while ``random-stop`` is the CRL authors' random agent, uniform over all six actions with STOP
ending its episode (their ``habitat_baselines/rl/ppo/ppo_trainer.py`` with ``RL.PPO.random``:
``self.envs.action_spaces[0].sample()``), whose episodes last a few steps.
"""

from __future__ import annotations

from dataclasses import dataclass

from crl_bench.augment import frames_to_float_chw
from crl_bench.methods.base import Method, register_method
from crl_bench.methods.simclr import SimCLRLearner


@dataclass(frozen=True)
class CRLSettings:
    """The ``crl`` method's fields of :class:`crl_bench.profiles.PretrainConfig`: the CRL reward (the
    diagnostics score it on every method's SimCLR model too)."""

    crl_reward_offset: float = 1.0
    """The constant the CRL reward adds to ``-sim(z1, z2)`` (the paper, l. 268: "we further add a
    constant of 1 to all rewards"; the authors' code, yilundu/crl: 1.2). The reward is divided by a
    scale, never centred, so the constant is a per-step bonus for not ending an episode."""
    crl_reward_pairs: int = 1
    """Pairs of augmented views the CRL reward of a frame is averaged over (1: the paper's
    ``r = -sim(x1, x2)`` of one pair, as the authors' code). K > 1 is a variance-reduction variant,
    not the paper's: one pair's reward is mostly augmentation noise (docs/decisions.md)."""


@register_method
class CRL(Method):
    """PPO on the contrastive numerator reward; SimCLR on the collected frames."""

    name = "crl"

    def __init__(self, cfg, device):
        super().__init__(cfg, device)
        self.simclr = SimCLRLearner(cfg, device, self.generator)

    reward_per_frame = True  # the representation only changes after the rollout

    def intrinsic_reward(self, frames, dones):
        self.simclr.eval()
        x = frames_to_float_chw(frames.to(self.device))
        return self.simclr.view_dissimilarity(x, pairs=self.cfg.crl_reward_pairs)

    def update(self, frames, dones):
        return {"contrastive_loss": self.simclr.fit(self, frames)}

    def export_encoder(self):
        return self.simclr.encoder

    def modules(self):
        return {"simclr": self.simclr}

    def optimizers(self):
        return {"simclr": self.simclr.optimizer}


@register_method
class RandomExploration(CRL):
    """Uniformly random actions but STOP; SimCLR on the collected frames (CRL's model, never asked
    for a reward). A walker: its episodes last the step limit, as a learnt explorer's."""

    name = "random"
    uses_policy = False
    random_stops = False
    """Whether the random actions include STOP (which ends an exploration episode)."""


@register_method
class RandomStopExploration(RandomExploration):
    """The CRL authors' random agent: uniform over all six actions, STOP ending its episode (module doc)."""

    name = "random-stop"
    random_stops = True
