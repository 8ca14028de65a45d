"""Frozen features, linear probes with early stopping, k-NN and same-place retrieval.

The paper's protocol (Table 3): a linear classifier on frozen average-pooled features (the
encoder's output; every registered encoder ends in a global average pool or, for the small CNN,
a linear layer after one), trained with Adam at lr 1e-3, stopped early on the validation loss.
Here the features are standardised with the fit set's mean and standard deviation, the weights
start at zero, minibatches come from a seeded generator and the weights of the best validation
epoch are kept, so the same features and seed give the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

__all__ = ["LinearProbeConfig", "extract_features", "fit_linear", "knn_scores", "place_hits"]


@torch.no_grad()
def extract_features(encoder: torch.nn.Module, frames: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Features (N, D) float32 of uint8 frames (N, H, W, 3), batched, in eval mode without gradients."""
    encoder.eval()
    out = []
    for i in range(0, len(frames), batch_size):
        x = torch.from_numpy(np.ascontiguousarray(frames[i:i + batch_size])).permute(0, 3, 1, 2).float() / 255.0
        out.append(encoder(x).float().cpu().numpy())
    dim = getattr(encoder, "feature_dim", 0)
    return np.concatenate(out) if out else np.zeros((0, dim), np.float32)


@dataclass(frozen=True)
class LinearProbeConfig:
    """Training settings of a linear probe."""

    lr: float = 1e-3
    """Adam learning rate (the paper's)."""
    batch_size: int = 64
    max_epochs: int = 500
    patience: int = 20
    """Stop after this many epochs without a lower validation loss."""
    weight_decay: float = 0.0
    seed: int = 0


def fit_linear(x_fit: np.ndarray, y_fit: np.ndarray, x_stop: np.ndarray, y_stop: np.ndarray,
               x_test: np.ndarray, num_outputs: int, multilabel: bool = False,
               cfg: LinearProbeConfig = LinearProbeConfig()) -> tuple[np.ndarray, dict]:
    """Fit a linear probe on (x_fit, y_fit), early-stopped on (x_stop, y_stop); score x_test.

    Args:
        x_fit, x_stop, x_test: features (N, D).
        y_fit, y_stop: class indices (N,) or, with ``multilabel``, bool (N, num_outputs).
        num_outputs: classes (or labels).
        multilabel: independent sigmoid outputs with binary cross-entropy instead of a softmax.
        cfg: training settings.

    Returns:
        (test scores (N_test, num_outputs): logits, info: ``epochs``, ``best_epoch``, ``stop_loss``).

    Runs on one torch thread (restored after): for a linear layer on a few thousand rows, more
    threads only add synchronisation (10x slower on a busy 2-core CPU).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _fit_linear(x_fit, y_fit, x_stop, y_stop, x_test, num_outputs, multilabel, cfg)
    finally:
        torch.set_num_threads(threads)


def _fit_linear(x_fit, y_fit, x_stop, y_stop, x_test, num_outputs: int, multilabel: bool,
                cfg: LinearProbeConfig) -> tuple[np.ndarray, dict]:
    mean = x_fit.mean(axis=0, keepdims=True)
    std = x_fit.std(axis=0, keepdims=True) + 1e-6

    def prep(x):
        return torch.from_numpy(((x - mean) / std).astype(np.float32))

    xf, xs, xt = prep(x_fit), prep(x_stop), prep(x_test)
    if multilabel:
        yf, ys = torch.from_numpy(y_fit.astype(np.float32)), torch.from_numpy(y_stop.astype(np.float32))

        def loss_fn(logits, y):
            return F.binary_cross_entropy_with_logits(logits, y)
    else:
        yf, ys = torch.from_numpy(y_fit.astype(np.int64)), torch.from_numpy(y_stop.astype(np.int64))

        def loss_fn(logits, y):
            return F.cross_entropy(logits, y)

    layer = torch.nn.Linear(xf.shape[1], num_outputs)
    torch.nn.init.zeros_(layer.weight)
    torch.nn.init.zeros_(layer.bias)
    opt = torch.optim.Adam(layer.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator().manual_seed(cfg.seed)
    best = (float("inf"), 0, {k: v.clone() for k, v in layer.state_dict().items()})
    epoch = 0
    for epoch in range(1, cfg.max_epochs + 1):
        perm = torch.randperm(len(xf), generator=gen)
        for i in range(0, len(xf), cfg.batch_size):
            b = perm[i:i + cfg.batch_size]
            opt.zero_grad()
            loss_fn(layer(xf[b]), yf[b]).backward()
            opt.step()
        with torch.no_grad():
            stop_loss = float(loss_fn(layer(xs), ys))
        if stop_loss < best[0] - 1e-5:
            best = (stop_loss, epoch, {k: v.clone() for k, v in layer.state_dict().items()})
        elif epoch - best[1] >= cfg.patience:
            break
    layer.load_state_dict(best[2])
    with torch.no_grad():
        scores = layer(xt).numpy()
    return scores, {"epochs": epoch, "best_epoch": best[1], "stop_loss": round(best[0], 6)}


def _unit(x: np.ndarray) -> np.ndarray:
    return x / (np.linalg.norm(x, axis=1, keepdims=True) + 1e-12)


def knn_scores(x_bank: np.ndarray, y_bank: np.ndarray, x_query: np.ndarray, num_outputs: int, k: int = 20,
               temperature: float = 0.07, multilabel: bool = False) -> np.ndarray:
    """Weighted k-NN scores (N_query, num_outputs): the ``k`` most cosine-similar bank items vote
    with weight ``exp(similarity / temperature)`` (class indices, or bool label rows with
    ``multilabel``), normalised to sum to 1 over the neighbours."""
    sim = _unit(x_query) @ _unit(x_bank).T
    k = min(k, len(x_bank))
    nn = np.argpartition(-sim, k - 1, axis=1)[:, :k]
    w = np.exp((np.take_along_axis(sim, nn, axis=1).astype(np.float64) - 1.0) / temperature)
    w /= w.sum(axis=1, keepdims=True)
    if multilabel:
        return np.einsum("qk,qkc->qc", w, y_bank[nn].astype(np.float64))
    out = np.zeros((len(x_query), num_outputs))
    np.add.at(out, (np.arange(len(x_query))[:, None], y_bank[nn]), w)
    return out


def place_hits(features: np.ndarray, house: np.ndarray, role: np.ndarray, pair: np.ndarray) -> np.ndarray:
    """Same-place retrieval: per query (role 0), whether its most cosine-similar frame among the
    gallery of its house (positives, role 1, and distractors, role 2) is its own positive."""
    f = _unit(features)
    queries = np.nonzero(role == 0)[0]
    hits = np.zeros(len(queries), dtype=bool)
    for n, q in enumerate(queries):
        gallery = np.nonzero((house == house[q]) & (role > 0))[0]
        best = gallery[int(np.argmax(f[gallery] @ f[q]))]
        hits[n] = role[best] == 1 and pair[best] == pair[q]
    return hits
