"""End-to-end sanity check: recurrent PPO (ActorCritic + RolloutStorage + ppo_math) learns a toy task.

The fake batched env shows a constant image and pays +1 for action 1, 0 otherwise; episodes are
truncated after 8 steps (so the time-limit bootstrap path is exercised too).
"""

from __future__ import annotations

import pytest
import torch

from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import ActorCritic
from crl_bench.rl.ppo_math import ppo_losses
from crl_bench.rl.storage import RolloutStorage, obs_spec_from_batch

SIZE = 36
EPISODE_LEN = 8


class ConstantImageEnv:
    """N envs: constant grey rgb, reward 1 for action 1, truncation after ``EPISODE_LEN`` steps."""

    def __init__(self, num_envs: int):
        self.num_envs = num_envs
        self.t = torch.zeros(num_envs, dtype=torch.long)

    def _obs(self) -> dict[str, torch.Tensor]:
        return {"rgb": torch.full((self.num_envs, SIZE, SIZE, 3), 128, dtype=torch.uint8)}

    def reset(self) -> dict[str, torch.Tensor]:
        self.t.zero_()
        return self._obs()

    def step(self, actions: torch.Tensor):
        """Returns ``(obs, reward, terminated, truncated, final_obs)`` with auto-reset."""
        reward = (actions == 1).float()
        self.t += 1
        truncated = self.t >= EPISODE_LEN
        self.t[truncated] = 0
        obs = self._obs()
        return obs, reward, torch.zeros_like(truncated), truncated, obs


@pytest.fixture
def one_thread():
    """Tiny models run fastest on one thread (and do not suffer from a busy machine's other jobs)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_ppo_learns_constant_reward_action(one_thread):
    torch.manual_seed(0)
    num_envs, num_steps, gamma, lam = 4, 8, 0.9, 0.95
    env = ConstantImageEnv(num_envs)
    policy = ActorCritic(make_encoder("small_cnn", SIZE), None, hidden_size=32, visual_size=32)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3, eps=1e-5)
    obs = env.reset()
    storage = RolloutStorage(num_steps, num_envs, obs_spec_from_batch(obs), hidden_size=32)
    storage.reset(obs)

    def prob_of_action_1() -> float:
        with torch.no_grad():
            inputs = storage.step_inputs()
            dist, _, _ = policy(*inputs)
        return float(dist.probs[:, 1].mean())

    p_start = prob_of_action_1()
    for _ in range(30):
        policy.eval()
        for _ in range(num_steps):
            o, state, prev, starts = storage.step_inputs()
            a, lp, v, new_state = policy.act(o, state, prev, starts)
            next_obs, r, term, trunc, final_obs = env.step(a)
            boot = torch.zeros(num_envs)
            if trunc.any():  # value of the final observation, continuing the same episode
                boot = policy.get_value(final_obs, new_state, a, torch.zeros_like(trunc))
            storage.insert(next_obs, new_state, a, lp, v, r, term | trunc, trunc, boot)
        next_value = policy.get_value(*storage.step_inputs())
        adv, ret = storage.compute_gae(next_value, gamma, lam)
        policy.train()
        for _ in range(4):
            for mb in storage.recurrent_minibatches(adv, ret, 2):
                lp, ent, v = policy.evaluate_actions(
                    mb["obs"], mb["state0"], mb["prev_actions"], mb["episode_starts"], mb["actions"]
                )
                out = ppo_losses(
                    lp.flatten(),
                    mb["log_probs"].flatten(),
                    mb["advantages"].flatten(),
                    v.flatten(),
                    mb["values"].flatten(),
                    mb["returns"].flatten(),
                    ent.flatten(),
                    clip_coef=0.2,
                    value_clip=True,
                    normalize_advantages=True,
                )
                loss = out["policy_loss"] + 0.5 * out["value_loss"] - 0.01 * out["entropy"]
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
                opt.step()
        storage.after_update()
    p_end = prob_of_action_1()
    assert p_start < 0.3
    assert p_end > 0.9, f"P(action 1) went from {p_start:.3f} to only {p_end:.3f}"
