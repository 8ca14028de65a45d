"""Linear probes, k-NN and retrieval on synthetic features: separable sets are learnt, shuffled labels are not."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tolerance import accumulation_atol, layer_fan_ins

from crl_bench.models.encoders import make_encoder
from crl_bench.probes import metrics as M
from crl_bench.probes.linear import LinearProbeConfig, extract_features, fit_linear, knn_scores, place_hits


def blobs(n: int, classes: int = 5, dim: int = 32, seed: int = 0, spread: float = 0.5):
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(classes, dim)) * 3
    y = np.arange(n) % classes
    return (centres[y] + spread * rng.normal(size=(n, dim))).astype(np.float32), y


def test_separable_set_reaches_high_accuracy_shuffled_labels_chance():
    x, y = blobs(900)
    fit, stop, test = slice(0, 500), slice(500, 600), slice(600, 900)
    scores, info = fit_linear(x[fit], y[fit], x[stop], y[stop], x[test], 5)
    assert M.balanced_accuracy(scores.argmax(1), y[test]) > 0.97
    assert 1 <= info["best_epoch"] <= info["epochs"]
    knn = knn_scores(x[:600], y[:600], x[test], 5)
    assert M.balanced_accuracy(knn.argmax(1), y[test]) > 0.97
    ys = np.random.default_rng(1).permutation(y)
    scores, _ = fit_linear(x[fit], ys[fit], x[stop], ys[stop], x[test], 5)
    assert abs(M.balanced_accuracy(scores.argmax(1), ys[test]) - 0.2) < 0.1


def test_multilabel_probe_and_same_numbers_from_the_same_seed():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 16)).astype(np.float32)
    y = np.stack([x[:, 0] > 0, x[:, 1] + x[:, 2] > 0.5, x[:, 3] < -1], axis=1)
    a, _ = fit_linear(x[:400], y[:400], x[400:500], y[400:500], x[500:], 3, multilabel=True)
    assert M.mean_average_precision(a, y[500:]) > 0.9
    b, _ = fit_linear(x[:400], y[:400], x[400:500], y[400:500], x[500:], 3, multilabel=True)
    assert np.array_equal(a, b)
    c, _ = fit_linear(x[:400], y[:400], x[400:500], y[400:500], x[500:], 3, multilabel=True,
                      cfg=LinearProbeConfig(seed=1))
    assert not np.array_equal(a, c)
    knn = knn_scores(x[:500], y[:500], x[500:], 3, multilabel=True)
    assert knn.min() >= 0 and knn.max() <= 1 + 1e-9


def test_metrics_by_hand():
    scores = np.array([[0.9, 0.1, 0.0], [0.2, 0.7, 0.1], [0.1, 0.3, 0.6], [0.5, 0.4, 0.1]])
    y = np.array([0, 1, 1, 1])
    assert M.top_k_accuracy(scores, y, 1) == 0.5
    assert M.top_k_accuracy(scores, y, 2) == 1.0
    assert M.balanced_accuracy(scores.argmax(1), y) == pytest.approx((1 + 1 / 3) / 2)  # float64: approx's default
    assert M.balanced_accuracy(scores.argmax(1), y, idx=np.array([0, 0, 1])) == 1.0
    ap = M.average_precision(np.array([[0.9], [0.8], [0.7], [0.1]]), np.array([[True], [False], [True], [False]]))
    assert ap[0] == pytest.approx((1 + 2 / 3) / 2)
    assert np.isnan(M.average_precision(np.zeros((3, 1)), np.zeros((3, 1), bool))[0])
    assert M.recall_at_1(np.array([True, False, True, True])) == 0.75


def test_place_hits_and_features_of_a_real_encoder():
    f = np.eye(4, dtype=np.float32)[[0, 0, 1, 1, 2, 3]] + 0.01
    house = np.zeros(6, int)
    role = np.array([0, 1, 0, 1, 2, 2])
    pair = np.array([0, 0, 1, 1, -1, -1])
    assert place_hits(f, house, role, pair).tolist() == [True, True]
    pair_swapped = np.array([0, 1, 1, 0, -1, -1])
    assert place_hits(f, house, role, pair_swapped).tolist() == [False, False]
    torch.manual_seed(0)
    enc = make_encoder("small_cnn", 64)
    frames = np.random.default_rng(0).integers(0, 256, size=(5, 64, 64, 3), dtype=np.uint8)
    a = extract_features(enc, frames, batch_size=2)
    assert a.shape == (5, enc.feature_dim) and a.dtype == np.float32
    # batches of 2 against one batch of 5: float32 summation order (tests/tolerance.py)
    b = extract_features(enc, frames)
    assert np.allclose(a, b, rtol=0, atol=accumulation_atol(layer_fan_ins(enc), max(np.abs(a).max(), np.abs(b).max())))
