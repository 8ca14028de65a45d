"""IntrinsicRewardScaler: the three normalisations of PretrainConfig.reward_norm_stat, by hand."""

from __future__ import annotations

import pytest
import torch
from tolerance import elementwise_atol, scale_of

from crl_bench.rl.ppo_math import DiscountedReturnNormalizer, IntrinsicRewardScaler


def _same_steps(got: torch.Tensor, expect: torch.Tensor, steps: int) -> None:
    """The batched scaler against the step-by-step normaliser: the same float32 return recursion
    (two operations a step) and division, maybe in another order (tests/tolerance.py)."""
    torch.testing.assert_close(got, expect, rtol=0, atol=elementwise_atol(2 * steps + 2, scale_of(got, expect)))


def _rollout(seed=0, t=16, n=3):
    g = torch.Generator().manual_seed(seed)
    raw = torch.rand(t, n, generator=g)
    dones = torch.zeros(t, n, dtype=torch.bool)
    dones[5, 1] = dones[11, 0] = True
    return raw, dones


def test_return_std_is_the_step_by_step_return_normaliser():
    raw, dones = _rollout()
    ref = DiscountedReturnNormalizer(3, gamma=0.9)
    expect = torch.stack([ref(raw[t], dones[t]) for t in range(len(raw))])
    got = IntrinsicRewardScaler(3, gamma=0.9, stat="return_std")(raw, dones)
    _same_steps(got, expect, len(raw))


def test_reward_std_divides_by_the_std_of_all_raw_rewards():
    raw, dones = _rollout()
    got = IntrinsicRewardScaler(3, stat="reward_std")(raw, dones)
    var = raw.double().var(unbiased=False)
    # rtol: RunningMeanStd's epsilon count (1e-4 against 48 samples) moves the result by 1.5e-5
    # relative here; 1e-3 bounds that effect, not rounding (which is far below it)
    assert torch.allclose(got, raw / torch.sqrt(var).float(), rtol=1e-3)


def test_rollout_return_var_uses_one_return_per_env_per_rollout():
    raw, dones = _rollout()
    gamma = 0.9
    ret = torch.zeros(3, dtype=torch.float64)
    for t in range(len(raw)):
        ret = ret * gamma + raw[t].double()
        last = ret.clone()
        ret[dones[t]] = 0.0
    scaler = IntrinsicRewardScaler(3, gamma=gamma, stat="rollout_return_var")
    got = scaler(raw, dones)
    assert scaler.rms.count == pytest.approx(3 + 1e-4)  # three samples, not 48
    expect = raw / last.var(unbiased=False).float()
    assert torch.allclose(got, expect, rtol=1e-3)  # the epsilon count: 1e-4 against 3 samples, 3e-4 here


@pytest.mark.parametrize("stat", ["return_std", "reward_std", "rollout_return_var"])
def test_state_round_trip_continues_identically(stat):
    a = IntrinsicRewardScaler(3, stat=stat)
    a(*_rollout(0))
    b = IntrinsicRewardScaler(3, stat=stat)
    b.load_state_dict(a.state_dict())
    raw, dones = _rollout(1)
    assert torch.equal(a(raw, dones), b(raw, dones))


def test_loads_a_checkpoint_of_the_old_normaliser():
    old = DiscountedReturnNormalizer(3)
    raw, dones = _rollout()
    for t in range(len(raw)):
        old(raw[t], dones[t])
    new = IntrinsicRewardScaler(3)
    new.load_state_dict(old.state_dict())
    raw2, dones2 = _rollout(2)
    expect = torch.stack([old(raw2[t], dones2[t]) for t in range(len(raw2))])
    _same_steps(new(raw2, dones2), expect, len(raw2))


def test_unknown_stat_is_named():
    with pytest.raises(ValueError, match="rollout_return_var"):
        IntrinsicRewardScaler(3, stat="variance")
