"""Probe metrics on numpy arrays: top-k and balanced accuracy, average precision, Recall@1.

Each takes optional ``idx`` (indices of the evaluated items, repeats allowed) so the bootstrap in
:mod:`crl_bench.probes.report` can resample test items without copying predictions around.
"""

from __future__ import annotations

import numpy as np

__all__ = ["average_precision", "balanced_accuracy", "mean_average_precision", "recall_at_1", "top_k_accuracy"]


def _take(a: np.ndarray, idx) -> np.ndarray:
    return a if idx is None else a[idx]


def top_k_accuracy(scores: np.ndarray, y: np.ndarray, k: int = 1, idx=None) -> float:
    """Fraction of items whose true class is among the ``k`` highest of ``scores`` (N, C)."""
    scores, y = _take(scores, idx), _take(y, idx)
    k = min(k, scores.shape[1])
    top = np.argpartition(-scores, k - 1, axis=1)[:, :k]
    return float((top == y[:, None]).any(axis=1).mean())


def balanced_accuracy(pred: np.ndarray, y: np.ndarray, idx=None) -> float:
    """Mean over the classes present in ``y`` of the recall of each (chance: 1 / classes present)."""
    pred, y = _take(pred, idx), _take(y, idx)
    n = int(max(pred.max(initial=0), y.max(initial=0))) + 1
    total = np.bincount(y, minlength=n)
    hit = np.bincount(y[pred == y], minlength=n)
    present = total > 0
    return float((hit[present] / total[present]).mean())


def average_precision(scores: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Average precision per column of ``scores`` / bool ``y`` (N, C) (precision averaged at every
    positive, ranked by descending score; ties in input order); NaN where a column has no positive."""
    order = np.argsort(-scores, axis=0, kind="stable")
    ys = np.take_along_axis(y.astype(np.float64), order, axis=0)
    hits = np.cumsum(ys, axis=0)
    precision = hits / np.arange(1, len(ys) + 1)[:, None]
    pos = ys.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(pos > 0, (precision * ys).sum(axis=0) / pos, np.nan)


def mean_average_precision(scores: np.ndarray, y: np.ndarray, idx=None, columns=None) -> float:
    """Mean AP over ``columns`` (default: those with at least one positive and one negative)."""
    scores, y = _take(scores, idx), _take(y, idx)
    if columns is None:
        columns = np.nonzero(y.any(axis=0) & ~y.all(axis=0))[0]
    ap = average_precision(scores[:, columns], y[:, columns])
    return float(np.nanmean(ap)) if np.isfinite(ap).any() else float("nan")


def recall_at_1(hits: np.ndarray, idx=None) -> float:
    """Fraction of queries whose nearest gallery item is their positive (``hits``: bool per query)."""
    return float(_take(hits, idx).mean())
