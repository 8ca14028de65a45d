"""Probe tables: grouping by method, the random-init floor, bootstrap gaps and plain verdicts."""

from __future__ import annotations

import csv
import io

import numpy as np

from crl_bench.probes.report import ProbeRow, aggregate, bootstrap_gaps, csv_table, markdown_table, verdicts
from crl_bench.probes.tasks import TaskResult


def row(method, seed, acc, n=400, arch="small_cnn"):
    """A row whose room-type predictions are right on the first ``acc`` fraction of items."""
    y = np.arange(n) % 4
    pred = np.where(np.arange(n) < acc * n, y, (y + 1) % 4)
    res = TaskResult({"balanced_accuracy": float((pred == y).mean()), "top1": float((pred == y).mean())},
                     "class", pred, y)
    return ProbeRow(method, seed, f"{method}/{seed}", arch, {"room_type": res})


def test_aggregate_and_gap_intervals():
    rows = [row("random-init", s, 0.25 + 0.01 * s) for s in range(3)]
    rows += [row("crl", s, 0.6 + 0.01 * s) for s in range(3)] + [row("atc", 0, 0.26)]
    agg = aggregate(rows)
    assert agg["crl"]["room_type"]["balanced_accuracy"]["n"] == 3
    assert abs(agg["crl"]["room_type"]["balanced_accuracy"]["mean"] - 0.61) < 1e-9
    assert np.isnan(agg["atc"]["room_type"]["top1"]["se"])
    gaps = bootstrap_gaps(rows, n_boot=200, seed=0)
    g = gaps["crl"]["room_type"]
    assert abs(g["gap"] - 0.35) < 1e-9 and 0 < g["lo"] < g["gap"] < g["hi"]
    assert gaps["atc"]["room_type"]["lo"] < 0 < gaps["atc"]["room_type"]["hi"]  # no difference
    assert "random-init" not in gaps
    assert bootstrap_gaps(rows, n_boot=200, seed=0) == gaps  # same seed, same intervals
    text = markdown_table(rows, gaps, {"room_type": 0.25})
    assert text.index("| random-init |") < text.index("| atc |") < text.index("| crl |")
    assert "above random-init: crl; no difference: atc" in text
    table = list(csv.DictReader(io.StringIO(csv_table(rows, gaps))))
    crl = next(r for r in table if r["method"] == "crl" and r["metric"] == "balanced_accuracy")
    assert float(crl["ci_lo"]) > 0 and crl["n"] == "3"


def test_verdict_says_plainly_when_nothing_separates():
    rows = [row("random-init", 0, 0.3), row("crl", 0, 0.3)]
    lines = verdicts(bootstrap_gaps(rows, n_boot=100), ["room_type"])
    assert lines == ["- room_type (balanced_accuracy): no method differs from random-init "
                     "(every 95% interval holds 0)."]
