"""Method.batch_sampler: disjoint batches of a shuffled rollout (the paper's PPO-style minibatches)
or draws with replacement (PretrainConfig.rep_sampling)."""

from __future__ import annotations

import torch

from crl_bench.methods import method_class
from crl_bench.profiles import get_profile


def _ids(batch: torch.Tensor) -> list[int]:
    return [int(v) for v in (batch[:, 0, 0, 0] * 255).round().long()]  # each frame carries its index


def _rollout(t=4, n=5, size=64):
    frames = torch.zeros(t, n, size, size, 3, dtype=torch.uint8)
    frames[..., 0] = torch.arange(t * n, dtype=torch.uint8).reshape(t, n, 1, 1)
    return frames


def test_disjoint_batches_cover_the_rollout_once_per_pass():
    method = method_class("crl")(get_profile("smoke", rep_sampling="disjoint"), torch.device("cpu"))
    draw = method.batch_sampler(_rollout(), 5)
    first = [i for _ in range(4) for i in _ids(draw())]
    assert sorted(first) == list(range(20))  # four batches of five: every frame exactly once
    second = [i for _ in range(4) for i in _ids(draw())]
    assert sorted(second) == list(range(20)) and second != first  # a new shuffle for the next pass


def test_replacement_draws_repeat_frames():
    method = method_class("crl")(get_profile("smoke", rep_sampling="replacement"), torch.device("cpu"))
    draw = method.batch_sampler(_rollout(), 5)
    ids = [i for _ in range(8) for i in _ids(draw())]
    assert len(set(ids)) < len(ids)  # 40 draws from 20 frames with replacement repeat (p > 0.999)
