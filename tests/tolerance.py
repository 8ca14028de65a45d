"""Float tolerances the suite derives instead of picking, so that no test holds on one CPU only.

Two float32 computations of the same function can differ when they add in another order: a
convolution's blocking depends on the batch size and the CPU's vector width (oneDNN, MKL), an
LSTM run over a packed sequence sums in other chunks than one run per step. The difference is
rounding, and its size follows from the float32 unit roundoff ``u = 2**-24`` and the number of
terms each output adds up:

- One dot product of ``n`` terms carries a relative error above ``lambda * sqrt(n) * u`` with
  probability at most ``2 exp(-lambda**2 / 2)`` when the rounding errors are independent and of
  mean zero (Higham & Mary, "A new approach to probabilistic rounding error analysis", SIAM J.
  Sci. Comput. 41(5), 2019, Theorem 2.4). ``LAMBDA = 6`` makes that 3e-8 per output.
- A network adds such errors layer after layer; relative to the size of its activations they add
  to first order (normalisation layers and ReLUs keep relative errors), so the output's relative
  error is at most ``LAMBDA * u * sum(sqrt(n_l))`` over the layers ``l`` on its path.
- Two evaluations in different orders differ by at most the sum of their errors: twice that.

So :func:`accumulation_atol` is ``2 * LAMBDA * u * sum(sqrt(n_l)) * scale``, with ``scale`` the
largest magnitude of the output compared. It is a bound on rounding, not a fit to one machine:
on an AVX-512 AMD EPYC with torch 2.14, the suite's 134 such comparisons came to at most 1.7% of
it, also with the CPU kernels restricted (``make test``'s restricted step, below); set
``CRL_TOLERANCE_LOG=FILE`` to log each comparison's gap and bound. It is still far below what a
real dependence on the batch or the order gives: a BatchNorm left in training mode moves ResNet50's
features by ~2% of their scale, ~20x the bound (``tests/models/test_encoders.py`` checks that the
check fails on one), and the inputs the suite changes on purpose move outputs by >= 650x it.

``make test`` runs the numeric tests a second time with the CPU kernels restricted
(``ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=default MKL_ENABLE_INSTRUCTIONS=AVX2``, numpy
without AVX-512, one thread), so a tolerance that holds on one CPU only fails on the developers'
machine too.

Comparisons that need no tolerance say so where they are made: integers, copies, the same
tensor read twice, or one elementwise operation on the same inputs (IEEE 754 rounds ``+ - * /``
and ``sqrt`` correctly, so those give the same bits on every CPU). Elementwise chains of a few
transcendental functions (``exp``, ``log``, ``tanh``: vectorised approximations that differ by
ISA, within a few ulp) use :func:`elementwise_atol`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable

import torch

U32 = 2.0 ** -24
"""Unit roundoff of float32 (half of ``torch.finfo(torch.float32).eps``)."""
LAMBDA = 6.0
"""Higham & Mary's lambda: a dot product's error exceeds ``LAMBDA * sqrt(n) * u`` with probability < 3e-8."""
ULPS_PER_OP = 4.0
"""Error of one elementwise float32 operation in units of ``u``: 1 for ``+ - * / sqrt`` (correctly
rounded), a few for the vectorised ``exp``/``log``/``tanh`` (SLEEF's and glibc's are within 4)."""


def layer_fan_ins(module: torch.nn.Module, steps: int = 1) -> list[int]:
    """The number of terms each output of ``module``'s linear layers adds up: ``in/groups x kh x kw``
    per convolution, ``in_features`` per linear layer and, for an LSTM/GRU run ``steps`` steps, the
    input plus hidden size once per step (the recurrence carries each step's error into the next)."""
    fans: list[int] = []
    for m in module.modules():
        if isinstance(m, torch.nn.modules.conv._ConvNd):
            fans.append(m.in_channels // m.groups * math.prod(m.kernel_size))
        elif isinstance(m, torch.nn.Linear):
            fans.append(m.in_features)
        elif isinstance(m, torch.nn.RNNBase):
            fans.extend([m.input_size + m.hidden_size] * (m.num_layers * steps))
    if not fans:
        raise ValueError(f"{type(module).__name__} has no linear layer to derive a tolerance from")
    return fans


def accumulation_atol(fan_ins: Iterable[int], scale: float) -> float:
    """Absolute tolerance between two float32 evaluations of one function that sum in different
    orders: ``2 * LAMBDA * u * sum(sqrt(n))`` over the layers' fan-ins, times ``scale`` (the largest
    magnitude of the values compared). See the module docstring for the derivation."""
    return 2.0 * LAMBDA * U32 * sum(math.sqrt(n) for n in fan_ins) * float(scale)


def elementwise_atol(ops: int, scale: float) -> float:
    """Absolute tolerance between two float32 results of a chain of ``ops`` elementwise operations
    on values of magnitude up to ``scale`` (each within :data:`ULPS_PER_OP` ``u``, errors adding)."""
    return 2.0 * ULPS_PER_OP * U32 * ops * float(scale)


def scale_of(*tensors: torch.Tensor) -> float:
    """The largest magnitude among ``tensors`` (the ``scale`` of the tolerances above), at least the
    smallest normal float32 so a tolerance is never 0."""
    return max([float(t.detach().abs().max()) for t in tensors if t.numel()] + [torch.finfo(torch.float32).tiny])


def rounding_gap(a: torch.Tensor, b: torch.Tensor, fan_ins: Iterable[int]) -> tuple[float, float]:
    """The largest difference between ``a`` and ``b`` and the tolerance float32 summation order allows
    (:func:`accumulation_atol` at their scale)."""
    atol = accumulation_atol(fan_ins, scale_of(a, b))
    gap = float((a.detach().double() - b.detach().double()).abs().max()) if a.numel() else 0.0
    _log(gap, atol)
    return gap, atol


def assert_same_sum(actual: torch.Tensor, expected: torch.Tensor, fan_ins: Iterable[int], msg: str = "") -> None:
    """``actual`` equals ``expected`` up to float32 summation order (:func:`accumulation_atol` at
    the compared values' scale); the message names the tolerance and where it came from."""
    fan_ins = list(fan_ins)
    _, atol = rounding_gap(actual, expected, fan_ins)
    torch.testing.assert_close(
        actual, expected, rtol=0, atol=atol,
        msg=lambda m: f"{m}\n(tolerance {atol:.3g}: float32 summation order over {len(fan_ins)} layers with "
                      f"fan-ins up to {max(fan_ins)}, tests/tolerance.py) {msg}")


def assert_differs(a: torch.Tensor, b: torch.Tensor, fan_ins: Iterable[int], msg: str = "") -> None:
    """``a`` and ``b`` differ by more than float32 summation order could make them (the negative of
    :func:`assert_same_sum`: a change of input that must change the output)."""
    gap, atol = rounding_gap(a, b, fan_ins)
    assert gap > atol, f"outputs differ by {gap:.3g}, within the rounding bound {atol:.3g}: {msg}"


def _log(gap: float, atol: float) -> None:
    """With ``CRL_TOLERANCE_LOG=FILE``, append the comparison's gap and tolerance to FILE (JSON lines):
    how close each comparison comes to its bound on this CPU."""
    path = os.environ.get("CRL_TOLERANCE_LOG")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"test": os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0],
                                "gap": gap, "atol": atol, "ratio": gap / atol}) + "\n")
