"""The trainer's whole-rollout intrinsic rewards equal the step-by-step ones (same frames, same
normalisation order), including the final frames of episodes that ended mid-rollout."""

from __future__ import annotations

import torch
from ddp_worker import SIZE, NoiseEnv
from tolerance import assert_same_sum

from crl_bench.methods import method_class
from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import ActorCritic
from crl_bench.profiles import get_profile
from crl_bench.rl.pretraining import pretraining_trainer
from crl_bench.rl.storage import RolloutStorage, obs_spec_from_batch


class FinalFrameEnv(NoiseEnv):
    """NoiseEnv whose final observations differ from the next episode's first one."""

    def step(self, actions):
        obs, reward, term, trunc, info = super().step(actions)
        info["final_obs"] = {"rgb": 255 - obs["rgb"]}
        return obs, reward, term, trunc, info


def _rewards(per_rollout: bool, tmp_path, **overrides) -> torch.Tensor:
    torch.manual_seed(0)
    cfg = get_profile("smoke", method="crl", num_envs=3, rollout_steps=10, **overrides)
    method = method_class("crl")(cfg, torch.device("cpu"))
    method.reward_per_frame = per_rollout
    method.intrinsic_reward = lambda frames, dones: frames.float().mean(dim=(1, 2, 3)) / 255.0  # deterministic
    policy = ActorCritic(make_encoder("small_cnn", SIZE), None, hidden_size=16)
    envs = FinalFrameEnv(3)
    trainer = pretraining_trainer(cfg, envs, policy, method, tmp_path / f"{per_rollout}{sorted(overrides)}",
                                  device=torch.device("cpu"))
    obs, _ = envs.reset(seed=0)
    storage = RolloutStorage(cfg.rollout_steps, 3, obs_spec_from_batch(obs), hidden_size=16)
    storage.reset(obs, policy.initial_state(3))
    trainer.collect(storage)
    return storage.rewards.clone()


def test_rollout_rewards_match_step_rewards(tmp_path):
    per_step, per_rollout = _rewards(False, tmp_path), _rewards(True, tmp_path)
    assert per_step.shape == (10, 3) and per_step.abs().sum() > 0
    # the frame means sum SIZE^2 x 3 values per frame in batches of 3 or 30; the normaliser's running
    # statistics add 10 steps (tests/tolerance.py)
    assert_same_sum(per_step, per_rollout, [SIZE * SIZE * 3, 10])


def test_shuffled_rewards_are_a_permutation_of_the_real_ones(tmp_path):
    real, shuffled = _rewards(True, tmp_path), _rewards(True, tmp_path, reward_shuffle=True)
    assert not torch.equal(real, shuffled)
    # exact: the same computation twice, then a permutation
    assert torch.equal(real.flatten().sort().values, shuffled.flatten().sort().values)
