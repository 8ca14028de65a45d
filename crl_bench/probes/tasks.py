"""The probe tasks of one frozen encoder: features once per frame set, then every probe.

Tasks (primary metric first, the one the report's confidence intervals are about):

* ``room_type`` - 7-way room type of the camera's room (``room`` set): balanced accuracy, top-1,
  top-5, k-NN accuracy and balanced accuracy, and the balanced accuracy on the test frames with an
  object in view (``balanced_accuracy_objects_in_view``; many room frames are a bare wall, which no
  encoder could place; ``share_objects_in_view`` says how many are not);
* ``objects`` - which of 17 categories are visible (``room`` set, multi-label): mAP over the
  categories with positives and negatives in the test part, k-NN mAP;
* ``free_space`` - free distance ahead in 5 bins (``free`` set): balanced accuracy, top-1, k-NN
  balanced accuracy;
* ``same_place`` - retrieval among the frames of the same test house (``place`` set): Recall@1
  on cosine similarity of the features (no training);
* ``images`` - a user's image folder (optional): top-1, top-5, balanced accuracy, k-NN accuracy.

The first four are registered :class:`ProbeTask` s (:data:`PROBES`); a new probe task on the same
probe data is one file calling :func:`register_probe`, and the report, the tables and the
leaderboard's probe cell pick it up.

Each result keeps, besides its metrics, what is needed to recompute the primary metric on a
resample of the test items (:class:`TaskResult`), and the test house of every item (``groups``),
for the house (cluster) bootstrap of :mod:`crl_bench.probes.report`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from crl_bench.probes import labels as L
from crl_bench.probes import metrics as M
from crl_bench.probes.linear import LinearProbeConfig, extract_features, fit_linear, knn_scores, place_hits

__all__ = ["PRIMARY", "ProbeError", "PROBES", "ProbeTask", "TaskResult", "chance_levels", "probe_all", "register_probe"]


class ProbeError(ValueError):
    """Bad input to the probes (no encoders, an encoder the data does not fit, non-finite features)."""


PRIMARY = {"images": "top1"}
"""The primary metric of each task (the registered ones join it: :func:`register_probe`)."""


@dataclass
class TaskResult:
    """Metrics of one task and the test items' predictions (``kind``: ``class``, ``multilabel``, ``hits``);
    ``groups``: the cluster (test house) of each item, None when the items are independent (photos)."""

    metrics: dict[str, float]
    kind: str
    pred: np.ndarray
    target: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    groups: np.ndarray | None = None

    def primary(self, task: str, idx=None) -> float:
        """The task's primary metric on the test items ``idx`` (all when None)."""
        if self.kind == "hits":
            return M.recall_at_1(self.pred, idx)
        if self.kind == "multilabel":
            return M.mean_average_precision(self.pred, self.target, idx, columns=self.info["columns"])
        if PRIMARY[task] == "top1":
            p, t = (self.pred, self.target) if idx is None else (self.pred[idx], self.target[idx])
            return float((p == t).mean())
        return M.balanced_accuracy(self.pred, self.target, idx)

    @property
    def n_items(self) -> int:
        return len(self.pred)


@dataclass(frozen=True)
class ProbeTask:
    """A probe task: what the report shows and how it scores one encoder's features."""

    name: str
    primary: str
    """The metric the confidence intervals and the leaderboard are about (higher is better)."""
    columns: tuple[tuple[str, str], ...]
    """``(metric, header)`` of the report table's columns, the primary first."""
    run: Callable[[dict, dict, LinearProbeConfig], TaskResult]
    """``(features {set: (N, D)}, the probe data sets, the linear probe settings) -> TaskResult``."""
    chance: Callable[[dict], float] | None = None
    """What an uninformed predictor scores on the primary metric, from the probe data sets."""


PROBES: dict[str, ProbeTask] = {}
"""The registered probe tasks, in table order (:func:`register_probe`)."""


def register_probe(task: ProbeTask) -> ProbeTask:
    """Register a probe task (a new probe is one file calling this); its primary metric joins
    :data:`PRIMARY`. ValueError for a name taken by another task."""
    if task.name in PROBES and PROBES[task.name] != task:
        raise ValueError(f"probe task {task.name!r} is registered already")
    PROBES[task.name] = task
    PRIMARY[task.name] = task.primary
    return task


def _parts(a: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.nonzero(a["part"] == k)[0] for k in range(3))


def _classify(feats, y, parts, n_classes: int, cfg: LinearProbeConfig, top5: bool = True,
              groups: np.ndarray | None = None, subset: np.ndarray | None = None) -> TaskResult:
    fit, stop, test = parts
    scores, info = fit_linear(feats[fit], y[fit], feats[stop], y[stop], feats[test], n_classes, cfg=cfg)
    bank = np.concatenate([fit, stop])
    knn = knn_scores(feats[bank], y[bank], feats[test], n_classes)
    yt = y[test]
    pred, kpred = scores.argmax(axis=1), knn.argmax(axis=1)
    m = {"balanced_accuracy": M.balanced_accuracy(pred, yt), "top1": M.top_k_accuracy(scores, yt, 1)}
    if top5:
        m["top5"] = M.top_k_accuracy(scores, yt, 5)
    m["knn_accuracy"] = float((kpred == yt).mean())
    m["knn_balanced_accuracy"] = M.balanced_accuracy(kpred, yt)
    if subset is not None:  # the same probe, scored on the test items of a subset (``subset``: a mask of all items)
        keep = subset[test]
        bal = M.balanced_accuracy(pred[keep], yt[keep]) if keep.any() else float("nan")
        m["balanced_accuracy_objects_in_view"] = bal
        m["share_objects_in_view"] = float(keep.mean())
    return TaskResult(m, "class", pred, yt, info, None if groups is None else groups[test])


def _objects(feats, a, parts, cfg: LinearProbeConfig) -> TaskResult:
    fit, stop, test = parts
    y = a["objects"].astype(bool)
    cols = np.nonzero(y[test].any(0) & ~y[test].all(0) & y[fit].any(0) & ~y[fit].all(0))[0]
    scores, info = fit_linear(feats[fit], y[fit], feats[stop], y[stop], feats[test], y.shape[1], multilabel=True,
                              cfg=cfg)
    bank = np.concatenate([fit, stop])
    knn = knn_scores(feats[bank], y[bank], feats[test], y.shape[1], multilabel=True)
    ap = M.average_precision(scores[:, cols], y[test][:, cols])
    info = {**info, "columns": cols, "ap": {L.CATEGORIES[c]: round(float(v), 4) for c, v in zip(cols, ap)}}
    m = {"map": M.mean_average_precision(scores, y[test], columns=cols),
         "knn_map": M.mean_average_precision(knn, y[test], columns=cols)}
    return TaskResult(m, "multilabel", scores, y[test], info, a["house"][test])


def _gallery_sizes(place: dict[str, np.ndarray]) -> list[int]:
    q = np.nonzero(place["role"] == 0)[0]
    return [int(((place["house"] == place["house"][i]) & (place["role"] > 0)).sum()) for i in q]


def _objects_chance(sets) -> float:
    room = sets["room"]
    y = room["objects"][room["part"] == 2].astype(bool)
    cols = y.any(0) & ~y.all(0)
    return float(y[:, cols].mean()) if cols.any() else float("nan")


def _same_place(feats, sets, cfg) -> TaskResult:
    place = sets["place"]
    hits = place_hits(feats["place"], place["house"], place["role"], place["pair"])
    return TaskResult({"recall_at_1": M.recall_at_1(hits)}, "hits", hits, groups=place["house"][place["role"] == 0])


for _task in (
    ProbeTask("room_type", "balanced_accuracy",
              (("balanced_accuracy", "room type bal. acc."), ("top1", "room type top-1"),
               ("top5", "room type top-5"), ("knn_accuracy", "room type k-NN acc."),
               ("balanced_accuracy_objects_in_view", "room type bal. acc., objects in view")),
              lambda f, s, cfg: _classify(f["room"], s["room"]["room_type"].astype(np.int64), _parts(s["room"]),
                                          len(L.ROOM_TYPES), cfg, groups=s["room"]["house"],
                                          subset=s["room"]["objects"].any(1)),
              lambda s: 1.0 / len(np.unique(s["room"]["room_type"][s["room"]["part"] == 2]))),
    ProbeTask("objects", "map", (("map", "objects mAP"), ("knn_map", "objects k-NN mAP")),
              lambda f, s, cfg: _objects(f["room"], s["room"], _parts(s["room"]), cfg), _objects_chance),
    ProbeTask("free_space", "balanced_accuracy",
              (("balanced_accuracy", "free space bal. acc."), ("knn_balanced_accuracy", "free space k-NN bal. acc.")),
              lambda f, s, cfg: _classify(f["free"], s["free"]["free_bin"].astype(np.int64), _parts(s["free"]),
                                          len(L.FREE_SPACE_NAMES), cfg, top5=False, groups=s["free"]["house"]),
              lambda s: 1.0 / len(np.unique(s["free"]["free_bin"][s["free"]["part"] == 2]))),
    ProbeTask("same_place", "recall_at_1", (("recall_at_1", "same place R@1"),), _same_place,
              lambda s: float(np.mean([1.0 / g for g in gallery])) if (gallery := _gallery_sizes(s["place"]))
              else float("nan")),
):
    register_probe(_task)
IMAGES_COLUMNS = (("top1", "images top-1"), ("top5", "images top-5"), ("knn_accuracy", "images k-NN acc."))
"""The report columns of the optional ``images`` task (a user's photo folder)."""


def chance_levels(sets: dict[str, dict[str, np.ndarray]]) -> dict[str, float]:
    """What a predictor without information scores on each task's primary metric (mAP: the mean
    positive rate over the evaluated categories; Recall@1: the mean of 1 / gallery size)."""
    return {name: t.chance(sets) for name, t in PROBES.items() if t.chance is not None}


def probe_all(encoder, sets: dict[str, dict[str, np.ndarray]], folder=None,
              cfg: LinearProbeConfig | None = None) -> tuple[dict[str, TaskResult], dict, dict]:
    """Run every probe task on one encoder.

    Args:
        encoder: a frozen :class:`crl_bench.models.encoders.Encoder` (eval mode).
        sets: the probe data (:func:`crl_bench.probes.data.load_probe_data`), frames at the encoder's size.
        folder: optional ``(ImageFolderData, frames)`` of a user's image folder.
        cfg: linear probe settings (default :class:`~crl_bench.probes.linear.LinearProbeConfig`).

    Returns:
        ({task: TaskResult}, timings in seconds (``features``, ``probes``), {set: features (N, D)}).
    """
    cfg = cfg or LinearProbeConfig()
    t0 = time.perf_counter()
    feats = {name: extract_features(encoder, s["frames"]) for name, s in sets.items()}
    folder_feats = extract_features(encoder, folder[1]) if folder is not None else None
    for name, f in {**feats, **({"image folder": folder_feats} if folder is not None else {})}.items():
        bad = int((~np.isfinite(f)).any(axis=1).sum())
        if bad:
            raise ProbeError(f"the encoder gives non-finite features on {bad} of the {len(f)} frames of the probe "
                             f"set {name!r}; no probe is fitted on them: make the encoder finite on every image")
    t1 = time.perf_counter()
    out = {name: task.run(feats, sets, cfg) for name, task in PROBES.items()}
    if folder is not None:
        data = folder[0]
        out["images"] = _classify(folder_feats, data.labels, _parts({"part": data.part}), len(data.classes), cfg)
    return out, {"features": round(t1 - t0, 3), "probes": round(time.perf_counter() - t1, 3)}, feats
