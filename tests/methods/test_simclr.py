"""Tests for crl_bench.methods.simclr's InfoNCE against a loop worked out in float64."""

from __future__ import annotations

import math

import pytest
import torch
from tolerance import accumulation_atol

from crl_bench.methods.simclr import info_nce


def _info_nce_loop(z1: torch.Tensor, z2: torch.Tensor, tau: float) -> float:
    z = torch.cat([z1, z2]).double()
    z = z / z.norm(dim=1, keepdim=True)
    n, b = z.shape[0], z1.shape[0]
    total = 0.0
    for i in range(n):
        pos = (i + b) % n
        denom = sum(math.exp(float(z[i] @ z[j]) / tau) for j in range(n) if j != i)
        total += -math.log(math.exp(float(z[i] @ z[pos]) / tau) / denom)
    return total / n


@pytest.mark.parametrize("tau", [0.07, 0.5])
def test_info_nce_matches_loop(tau):
    g = torch.Generator().manual_seed(0)
    z1, z2 = torch.randn(5, 8, generator=g), torch.randn(5, 8, generator=g)
    # float32 against a float64 loop: logits are 8-term dot products of unit vectors over tau, and
    # the log-sum-exp adds 10 of them (tests/tolerance.py)
    atol = accumulation_atol([8, 8, 10], 1.0 / tau)
    assert info_nce(z1, z2, tau).item() == pytest.approx(_info_nce_loop(z1, z2, tau), rel=0, abs=atol)


def test_info_nce_aligned_views_score_lower_and_backprop():
    z = torch.eye(4, 8)
    aligned = info_nce(z, z.clone(), 0.1)
    shuffled = info_nce(z, z[[1, 2, 3, 0]], 0.1)
    assert aligned < shuffled
    z1 = torch.randn(4, 8, requires_grad=True)
    info_nce(z1, torch.randn(4, 8)).backward()
    assert torch.isfinite(z1.grad).all()
    with pytest.raises(ValueError):
        info_nce(torch.randn(4, 8), torch.randn(3, 8))
