"""The navigation metrics on hand-computed cases: DTW, nDTW and SDTW (VLN-CE's definitions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tolerance import elementwise_atol

from crl_bench import metrics

REF = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]


def _batched_dtw(path, reference, pad: int = 0) -> float:
    """DTW through the env's incremental rows (the reference padded with ``pad`` junk points)."""
    ref = torch.tensor(list(reference) + [(9.0, 9.0)] * pad, dtype=torch.float32)[None]
    row = None
    for p in path:
        row = metrics.dtw_row(row, ref, torch.tensor([p], dtype=torch.float32))
    return float(row[0, len(reference) - 1])


@pytest.mark.parametrize("path, expected", [
    (REF, 0.0),  # the reference itself
    ([(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)], 1.0),  # one point 1 m off: 0 + 1 + 0
    ([(0.0, 0.0)], 3.0),  # never moved: every reference point matched to the start, 0 + 1 + 2
    ([(0.0, 0.0), (0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (2.0, 0.0)], 0.0),  # repeats warp for free
    ([(0.0, 1.0), (1.0, 1.0), (2.0, 1.0)], 3.0),  # a parallel path 1 m to the side
    ([(0.0, 0.0), (2.0, 0.0)], 1.0),  # skips the middle point: it is matched to a neighbour, 1 m off
])
def test_dtw_on_hand_computed_paths(path, expected):
    # float64 sums of at most 5 small distances (error ~1e-15), then the batched float32 rows: at most
    # 10 operations on values up to 3 (tests/tolerance.py)
    assert metrics.dtw(path, REF) == pytest.approx(expected, abs=1e-12)
    assert _batched_dtw(path, REF, pad=4) == pytest.approx(expected, abs=elementwise_atol(10, 3.0))


def test_ndtw_and_sdtw_definitions():
    # nDTW = exp(-DTW / (|R| * d_th)), SDTW = success * nDTW
    d = metrics.dtw([(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)], REF)
    assert metrics.ndtw(d, len(REF), 3.0) == pytest.approx(math.exp(-1.0 / 9.0))
    assert metrics.ndtw(0.0, len(REF), 3.0) == 1.0
    assert metrics.ndtw(3.0, len(REF), 0.5) == pytest.approx(math.exp(-2.0))
    assert metrics.sdtw(True, 0.7) == 0.7 and metrics.sdtw(False, 0.7) == 0.0
    t = metrics.ndtw(torch.tensor([0.0, 1.0]), torch.tensor([3.0, 3.0]), 3.0)  # float32: a product, a division, exp
    assert torch.allclose(t, torch.tensor([1.0, math.exp(-1.0 / 9.0)]), rtol=0, atol=elementwise_atol(3, 1.0))
    assert torch.equal(metrics.sdtw(torch.tensor([True, False]), t), torch.tensor([1.0, 0.0]))


def test_ndtw_normalises_by_the_reference_length():
    a, b = [(0.0, 0.0), (1.0, 1.0)], [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]
    assert metrics.dtw(a, b) == pytest.approx(metrics.dtw(b, a))  # DTW itself is symmetric
    assert metrics.ndtw(metrics.dtw(a, b), len(b), 3.0) != metrics.ndtw(metrics.dtw(b, a), len(a), 3.0)


def test_batched_rows_match_the_reference_dtw_on_random_paths():
    rng = np.random.default_rng(0)
    for _ in range(30):
        q = rng.normal(size=(int(rng.integers(1, 15)), 2)) * 3
        r = rng.normal(size=(int(rng.integers(1, 12)), 2)) * 3
        # float32 rows against float64: a warping path crosses at most len(q) + len(r) cells, each
        # adding a distance (4 operations) and a sum to a total of at most the DTW itself
        ref = metrics.dtw(q, r)
        assert _batched_dtw(q.tolist(), r.tolist(), pad=int(rng.integers(0, 5))) == \
            pytest.approx(ref, rel=0, abs=elementwise_atol(5 * (len(q) + len(r)), max(ref, 1.0)))


def test_rows_of_several_envs_at_once():
    refs = torch.tensor([[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], [(0.0, 0.0), (0.0, 1.0), (9.0, 9.0)]])
    paths = [[(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)], [(0.0, 0.0), (0.0, 1.0), (0.0, 2.0)]]
    row = None
    for t in range(3):
        row = metrics.dtw_row(row, refs, torch.tensor([paths[0][t], paths[1][t]]))
    tol = elementwise_atol(10, 3.0)  # float32 rows: at most 10 operations on values up to 3
    assert float(row[0, 2]) == pytest.approx(1.0, abs=tol) and float(row[1, 1]) == pytest.approx(1.0, abs=tol)
    assert float(row[1, 1]) == pytest.approx(metrics.dtw(paths[1], [(0.0, 0.0), (0.0, 1.0)]), abs=tol)
