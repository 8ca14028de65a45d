"""``pointnav``: the visual encoder of a PPO agent trained end to end on ``CRL-PointNav-v0``.

The trainer runs on the PointNav task's ``train`` split with habitat's reward shaping (no
intrinsic reward); the policy's own encoder (``cfg.encoder``, not frozen) is what is exported.
"""

from __future__ import annotations

from crl_bench.methods.base import Method, register_method


@register_method
class PointNavAgent(Method):
    """Supervised by the PointNav reward; the policy encoder is the representation."""

    name = "pointnav"
    kind = "downstream"
    task = "pointnav"

    def __init__(self, cfg, device):
        super().__init__(cfg, device)
        self.policy = None  # set by the trainer: the policy whose encoder is exported

    def export_encoder(self):
        if self.policy is None:
            raise RuntimeError("pointnav exports the trained policy's encoder; the trainer has not attached one")
        return self.policy.encoder
