"""PPOTrainer settings reach the update (fake env: the trainer's batched-env interface)."""

from __future__ import annotations

import torch
from ddp_worker import SIZE, NoiseEnv

from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import ActorCritic
from crl_bench.profiles import get_downstream_profile
from crl_bench.rl.trainer import PPOTrainer


def _trained_weights(normalize: bool, tmp_path) -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    cfg = get_downstream_profile("smoke", "fake", num_envs=2, rollout_steps=8, total_frames=2 * 8 * 2,
                                 normalize_advantages=normalize, checkpoint_every=100)
    policy = ActorCritic(make_encoder("small_cnn", SIZE), None, hidden_size=16)
    PPOTrainer(cfg, NoiseEnv(2), policy, tmp_path / str(normalize), device=torch.device("cpu")).train(progress=False)
    return {k: v.clone() for k, v in policy.state_dict().items()}


def test_normalize_advantages_changes_the_update(tmp_path):
    raw, normalized = _trained_weights(False, tmp_path), _trained_weights(True, tmp_path)
    again = _trained_weights(False, tmp_path / "again")
    assert all(torch.equal(raw[k], again[k]) for k in raw)  # deterministic, so the difference is the flag's
    assert any(not torch.equal(raw[k], normalized[k]) for k in raw if raw[k].dtype.is_floating_point)
