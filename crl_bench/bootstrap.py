"""Statistics shared by the tables (downstream Table 1, the probe tables, pretraining summaries):
mean and standard error over seeds, and the cluster bootstrap.

Test frames (probes) and evaluation episodes (downstream) come in houses, and the items of one
house are correlated: resampling them as if independent makes intervals too narrow. So a replicate
resamples whole *clusters* (houses) with replacement and, independently, the seeds of each row
(pretraining seeds for probes, downstream seeds for Table 1); the gap of two rows is paired on the
clusters (the same houses for both) and unpaired on the seeds. The 95% interval is the percentile
interval of the replicates (2.5 and 97.5 percentiles, replicates that came out NaN left out).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ALPHA", "cluster_counts", "cluster_means", "cluster_members", "draw", "interval", "mean_se",
           "resample_items", "seed_means"]

ALPHA = 0.05
"""1 - the intervals' coverage (95%)."""


def mean_se(values) -> dict:
    """``{"mean", "se", "n"}`` of a sequence of per-seed values; ``se`` is the standard error
    (sample std with ddof 1 over sqrt(n)), NaN for a single value."""
    v = np.asarray(values, dtype=np.float64)
    se = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")
    return {"mean": float(v.mean()), "se": se, "n": int(len(v))}


def cluster_members(groups: np.ndarray | None, n: int) -> list[np.ndarray]:
    """Item indices of each distinct cluster of ``groups`` (one label per item, sorted label
    order); ``None``: every one of the ``n`` items is its own cluster."""
    if groups is None:
        return [np.array([i]) for i in range(n)]
    groups = np.asarray(groups)
    _, inverse = np.unique(groups, return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    return np.split(order, np.cumsum(np.bincount(inverse))[:-1])


def draw(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices in ``0..n-1`` drawn with replacement (one bootstrap resample of ``n`` things)."""
    return rng.integers(n, size=n)


def resample_items(members: list[np.ndarray], rng: np.random.Generator) -> np.ndarray:
    """Item indices of one cluster resample: as many clusters as there are, drawn with replacement,
    each bringing all its items (a cluster drawn twice brings them twice)."""
    return np.concatenate([members[c] for c in draw(len(members), rng)])


def cluster_counts(n_clusters: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n_clusters) int: how often each cluster is drawn in each replicate."""
    return np.stack([np.bincount(draw(n_clusters, rng), minlength=n_clusters) for _ in range(n_boot)])


def cluster_means(clusters: np.ndarray, values, counts: np.ndarray) -> np.ndarray:
    """(n_boot,) the mean of ``values`` (one per item; ``clusters``: each item's cluster index) over
    the items of each replicate's drawn clusters (``counts``: :func:`cluster_counts`, a cluster drawn
    twice counting its items twice); NaN where a replicate draws no cluster that holds an item."""
    k = counts.shape[1]
    total = np.bincount(clusters, weights=np.asarray(values, dtype=np.float64), minlength=k)
    n = np.bincount(clusters, minlength=k).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (counts @ total) / (counts @ n)


def seed_means(reps: list[np.ndarray], rng: np.random.Generator) -> np.ndarray:
    """(n_boot,) the mean over a resample of the seeds in every replicate (``reps``: one (n_boot,)
    array of replicates per seed, e.g. :func:`cluster_means`)."""
    v = np.stack(reps)  # (seeds, n_boot)
    picks = np.stack([draw(len(reps), rng) for _ in range(v.shape[1])])  # (n_boot, seeds)
    return v[picks, np.arange(v.shape[1])[:, None]].mean(axis=1)


def interval(replicates: np.ndarray) -> tuple[float, float]:
    """The 95% percentile interval of bootstrap replicates (NaN replicates ignored)."""
    lo, hi = np.nanpercentile(np.asarray(replicates, dtype=np.float64), [100 * ALPHA / 2, 100 * (1 - ALPHA / 2)])
    return float(lo), float(hi)
