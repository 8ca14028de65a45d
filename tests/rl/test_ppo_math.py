"""Tests for crl_bench.rl.ppo_math on numbers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tolerance import elementwise_atol

from crl_bench.rl.ppo_math import (
    DiscountedReturnNormalizer,
    RewardForwardFilter,
    RunningMeanStd,
    compute_gae,
    ppo_losses,
)

HAND = elementwise_atol(10, 10.0)
"""Tolerance of a float32 result checked against a number worked out by hand: every such check
below takes at most 10 elementwise operations (means over at most 3 values included) on values up to
10 (tests/tolerance.py). Comparisons in float64 or of copies say so where they are made."""

# ----------------------------------------------------------------------------- GAE


def _gae_case():
    """Two envs, three steps, gamma 0.9, lambda 0.8.

    Env 0: truncated after step 1 (final-observation value 4.0), then a new episode.
        t=2: delta = 3 + 0.9 * 2.0 (next_value) - 1.5          = 3.3     A = 3.3
        t=1: r' = 2 + 0.9 * 4.0 = 5.6; done: delta = 5.6 - 1.0  = 4.6     A = 4.6
        t=0: delta = 1 + 0.9 * 1.0 - 0.5 = 1.4;  A = 1.4 + 0.72 * 4.6 = 4.712
    Env 1: terminated after step 0 (no bootstrap; its bootstrap values are NaN garbage).
        t=2: delta = 1 + 0.9 * 0.0 - 1 = 0                               A = 0
        t=1: delta = 0 + 0.9 * 1 - 1 = -0.1;  A = -0.1 + 0.72 * 0       = -0.1
        t=0: done: delta = 1 - 1 = 0                                     A = 0
    """
    rewards = torch.tensor([[1.0, 1.0], [2.0, 0.0], [3.0, 1.0]])
    values = torch.tensor([[0.5, 1.0], [1.0, 1.0], [1.5, 1.0]])
    dones = torch.tensor([[0, 1], [1, 0], [0, 0]], dtype=torch.bool)
    truncated = torch.tensor([[0, 0], [1, 0], [0, 0]], dtype=torch.bool)
    nan = float("nan")
    bootstrap = torch.tensor([[nan, nan], [4.0, nan], [nan, nan]])
    next_value = torch.tensor([2.0, 0.0])
    expected_adv = torch.tensor([[4.712, 0.0], [4.6, -0.1], [3.3, 0.0]])
    return rewards, values, dones, truncated, bootstrap, next_value, expected_adv


def test_gae_hand_computed_truncation_and_termination():
    rewards, values, dones, truncated, bootstrap, next_value, expected = _gae_case()
    adv, ret = compute_gae(rewards, values, dones, truncated, bootstrap, next_value, 0.9, 0.8)
    torch.testing.assert_close(adv, expected, rtol=0, atol=HAND)
    torch.testing.assert_close(ret, expected + values, rtol=0, atol=HAND)


def test_gae_truncated_implies_done():
    rewards, values, dones, truncated, bootstrap, next_value, expected = _gae_case()
    dones = dones.clone()
    dones[1, 0] = False  # only the truncated flag says the episode ended
    adv, _ = compute_gae(rewards, values, dones, truncated, bootstrap, next_value, 0.9, 0.8)
    torch.testing.assert_close(adv, expected, rtol=0, atol=HAND)


def test_gae_without_truncation_matches_lambda_one_returns():
    # lam = 1, no dones: advantages + values are the discounted returns bootstrapped from next_value.
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.3], [0.2], [0.1]])
    dones = torch.zeros(3, 1)
    _, ret = compute_gae(rewards, values, dones, None, None, torch.tensor([10.0]), 0.5, 1.0)
    # R2 = 3 + 0.5*10 = 8; R1 = 2 + 0.5*8 = 6; R0 = 1 + 0.5*6 = 4
    torch.testing.assert_close(ret, torch.tensor([[4.0], [6.0], [8.0]]), rtol=0, atol=HAND)


def test_gae_shape_errors():
    r = torch.zeros(3, 2)
    with pytest.raises(ValueError, match="next_value"):
        compute_gae(r, r, r, None, None, torch.zeros(3), 0.99, 0.95)
    with pytest.raises(ValueError, match="bootstrap_values"):
        compute_gae(r, r, r, torch.ones(3, 2), None, torch.zeros(2), 0.99, 0.95)
    with pytest.raises(ValueError, match="truncated"):
        compute_gae(r, r, r, torch.ones(2, 2), None, torch.zeros(2), 0.99, 0.95)


# ----------------------------------------------------------------------------- PPO losses


def _ppo_inputs():
    ratio = torch.tensor([1.5, 0.5, 1.1])
    new_logprob = ratio.log().requires_grad_(True)
    old_logprob = torch.zeros(3)
    adv = torch.tensor([1.0, 1.0, -2.0])
    new_v = torch.tensor([1.0, 3.0, 0.5], requires_grad=True)
    old_v = torch.tensor([0.0, 2.9, 0.5])
    returns = torch.tensor([2.0, 2.0, 0.5])
    entropy = torch.tensor([0.1, 0.2, 0.3])
    return ratio, new_logprob, old_logprob, adv, new_v, old_v, returns, entropy


def test_ppo_losses_clipping_hand_computed():
    ratio, new_lp, old_lp, adv, new_v, old_v, ret, ent = _ppo_inputs()
    out = ppo_losses(
        new_lp, old_lp, adv, new_v, old_v, ret, ent, 0.2, value_clip=True, normalize_advantages=False
    )
    # -A*r = [-1.5, -0.5, 2.2]; -A*clip(r) = [-1.2, -0.8, 2.2]; max = [-1.2, -0.5, 2.2]
    assert out["policy_loss"].item() == pytest.approx(0.5 / 3, abs=HAND)
    # unclipped (V-R)^2 = [1, 1, 0]; clipped V = [0.2, 3.0, 0.5] -> [3.24, 1, 0]; 0.5 * mean(max)
    assert out["value_loss"].item() == pytest.approx(0.5 * 4.24 / 3, abs=HAND)
    assert out["entropy"].item() == pytest.approx(0.2, abs=HAND)
    assert out["clipfrac"].item() == pytest.approx(2 / 3, abs=HAND)
    kl = sum((r - 1) - math.log(r) for r in (1.5, 0.5, 1.1)) / 3
    assert out["approx_kl"].item() == pytest.approx(kl, abs=HAND)
    assert not out["approx_kl"].requires_grad and not out["clipfrac"].requires_grad

    (out["policy_loss"] + out["value_loss"]).backward()
    # sample 0 is clipped (ratio 1.5 > 1.2 with A > 0): no gradient; the others: -A * r / 3
    torch.testing.assert_close(new_lp.grad, torch.tensor([0.0, -0.5 / 3, 2.2 / 3]), rtol=0, atol=HAND)
    # value grads: sample 0 clipped branch wins (no grad), sample 1 unclipped: 0.5*2*(3-2)/3
    torch.testing.assert_close(new_v.grad, torch.tensor([0.0, 1.0 / 3, 0.0]), rtol=0, atol=HAND)


def test_ppo_losses_unclipped_value_and_normalized_advantages():
    ratio, new_lp, old_lp, adv, new_v, old_v, ret, ent = _ppo_inputs()
    out = ppo_losses(
        new_lp, old_lp, adv, new_v, old_v, ret, ent, 0.2, value_clip=False, normalize_advantages=True
    )
    assert out["value_loss"].item() == pytest.approx(0.5 * 2 / 3, abs=HAND)
    a = (adv - adv.mean()) / (adv.std() + 1e-8)
    expected = torch.max(-a * ratio, -a * ratio.clamp(0.8, 1.2)).mean()
    assert out["policy_loss"].item() == pytest.approx(expected.item(), abs=HAND)


# ----------------------------------------------------------------------------- normalisers


def test_running_mean_std_parallel_update_matches_numpy():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(100, 4))
    rms = RunningMeanStd((4,), epsilon=0.0)
    for chunk in np.split(data, [10, 37, 80]):
        rms.update(chunk)
    # float64 on both sides (Chan et al.'s parallel update against numpy's two-pass): 100 samples,
    # a relative error of ~100 x 1.1e-16, far inside 1e-10.
    np.testing.assert_allclose(rms.mean.numpy(), data.mean(0), rtol=1e-10)
    np.testing.assert_allclose(rms.var.numpy(), data.var(0), rtol=1e-10)
    assert rms.count == 100
    x = torch.tensor(data[:2], dtype=torch.float32)
    out = rms.normalize(x)
    assert out.dtype == torch.float32
    expected = (data[:2] - data.mean(0)) / np.sqrt(data.var(0) + 1e-8)
    # float32 input and output: a subtraction and a division on inputs of magnitude |x| / std
    # (an absolute tolerance: a relative one fails where x is near the mean)
    np.testing.assert_allclose(out.numpy(), expected, rtol=0,
                               atol=elementwise_atol(3, np.abs(data[:2]).max() / np.sqrt(data.var(0)).min()))
    assert isinstance(rms.normalize(data[:2], clip=5.0), np.ndarray)
    with pytest.raises(ValueError):
        rms.update(np.zeros((3, 5)))


def test_running_mean_std_state_roundtrip():
    rms = RunningMeanStd((2,))
    rms.update(torch.randn(10, 2))
    other = RunningMeanStd((2,))
    other.load_state_dict(rms.state_dict())
    assert torch.equal(other.var, rms.var)  # exact: a copy
    assert other.count == rms.count


def test_reward_forward_filter_resets_after_done():
    f = RewardForwardFilter(1, gamma=0.5)
    outs = [f.update(torch.tensor([1.0]), torch.tensor([d])).item() for d in (True, False, False)]
    assert outs == [1.0, 1.0, 1.5]  # reset after step 0, then 1, 1 + 0.5


def test_discounted_return_normalizer_constant_reward_hand_computed():
    # Constant reward 1, gamma 0.5, one env: R = 1, 1.5, 1.75.
    # mean = 17/12; deviations -5/12, 1/12, 4/12 -> population var = (25 + 1 + 16) / 144 / 3 = 7/72.
    norm = DiscountedReturnNormalizer(1, gamma=0.5, eps=0.0, rms_epsilon=0.0)
    out = norm(torch.ones(3, 1))
    torch.testing.assert_close(out, torch.full((3, 1), 1.0 / math.sqrt(7 / 72)), rtol=0, atol=HAND)
    # the default count epsilon (1e-4, as baselines) only perturbs this slightly: the variance by
    # ~1e-4 / 3 relative, so 1e-3 is a bound on the epsilon's effect, not on rounding
    norm2 = DiscountedReturnNormalizer(1, gamma=0.5)
    assert norm2(torch.ones(3, 1))[0, 0].item() == pytest.approx(1.0 / math.sqrt(7 / 72), rel=1e-3)


def test_discounted_return_normalizer_carries_return_across_calls_and_resets():
    # Step-by-step calls: R = 2, then 2*1 + 2 = 4 (gamma 1), done after step 1 -> next R = 2.
    norm = DiscountedReturnNormalizer(1, gamma=1.0, eps=0.0, rms_epsilon=0.0)
    norm(torch.tensor([2.0]), torch.tensor([False]))
    out = norm(torch.tensor([2.0]), torch.tensor([True]))
    # R values so far: 2, 4 -> var = 1; reward 2 / 1
    assert out.item() == pytest.approx(2.0, abs=HAND)
    out = norm(torch.tensor([2.0]), torch.tensor([False]))
    # R values: 2, 4, 2 -> mean 8/3, var = ((2/3)^2 * 2 + (4/3)^2) / 3 = 8/9
    assert out.item() == pytest.approx(2.0 / math.sqrt(8 / 9), abs=HAND)
    assert out.shape == (1,)
    state = norm.state_dict()
    again = DiscountedReturnNormalizer(1, gamma=1.0)
    again.load_state_dict(state)
    assert torch.equal(again.rms.var, norm.rms.var)  # exact: a copy
