"""The derived float tolerances (tests/tolerance.py): fan-ins counted per layer kind, and the
restricted-kernel step of ``make test`` really runs the restricted kernels."""

from __future__ import annotations

import math
import os

import pytest
import torch
from tolerance import U32, accumulation_atol, layer_fan_ins


def test_fan_ins_per_layer_kind():
    net = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3), torch.nn.Conv2d(8, 8, 3, groups=4), torch.nn.Linear(5, 2))
    assert layer_fan_ins(net) == [27, 18, 5]
    assert layer_fan_ins(torch.nn.LSTM(4, 6), steps=3) == [10, 10, 10]
    with pytest.raises(ValueError, match="no linear layer"):
        layer_fan_ins(torch.nn.ReLU())


def test_accumulation_bound_formula():
    # 2 x lambda x u x sum(sqrt(n)) x scale
    assert accumulation_atol([4, 9], 2.0) == pytest.approx(2 * 6.0 * U32 * (2 + 3) * 2.0, rel=1e-12)
    assert accumulation_atol([100], 1.0) < 1e-5 < accumulation_atol([100] * 20, 1.0)
    assert math.isclose(U32, torch.finfo(torch.float32).eps / 2)


@pytest.mark.skipif(os.environ.get("ATEN_CPU_CAPABILITY") != "default", reason="only under make test's restricted step")
def test_restricted_step_runs_the_default_kernels():
    assert torch.backends.cpu.get_cpu_capability() == "DEFAULT"
    assert torch.get_num_threads() == 1
