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


def test_house_bootstrap_is_wider_when_the_signal_is_one_house():
    """All of crl's advantage lies in the frames of one test house out of 10: resampling frames as
    if independent calls it a sure gain, resampling houses says it may well be none."""
    n_houses, per_house = 10, 40
    house = np.repeat(np.arange(n_houses), per_house)
    y = np.arange(len(house)) % 4
    floor_pred = np.where(np.arange(len(house)) % 8 < 2, y, (y + 1) % 4)  # right on a quarter, everywhere
    crl_pred = np.where(house == 0, y, floor_pred)

    def mk(method, pred):
        acc = float((pred == y).mean())
        res = TaskResult({"balanced_accuracy": acc, "top1": acc}, "class", pred, y, groups=house)
        return ProbeRow(method, 0, method, "small_cnn", {"room_type": res})

    rows = [mk("random-init", floor_pred), mk("crl", crl_pred)]
    frames = bootstrap_gaps(rows, n_boot=400, seed=0, unit="item")["crl"]["room_type"]
    houses = bootstrap_gaps(rows, n_boot=400, seed=0)["crl"]["room_type"]
    assert frames["gap"] == houses["gap"] and 0.05 < houses["gap"] < 0.1
    assert houses["unit"] == "house" and houses["clusters"] == n_houses and frames["clusters"] == len(house)
    assert frames["lo"] > 0  # the frame bootstrap: a clear gain
    assert houses["lo"] <= 0 < houses["hi"]  # the house bootstrap: could be nothing
    assert houses["hi"] - houses["lo"] > 2 * (frames["hi"] - frames["lo"])
    assert "test houses" in markdown_table(rows, {"crl": {"room_type": houses}})


def test_cluster_members_and_resamples():
    from crl_bench.bootstrap import cluster_counts, cluster_members, resample_items

    members = cluster_members(np.array([3, 1, 3, 2, 1]), 5)
    assert [m.tolist() for m in members] == [[1, 4], [3], [0, 2]]
    assert [m.tolist() for m in cluster_members(None, 3)] == [[0], [1], [2]]
    rng = np.random.default_rng(0)
    idx = resample_items(members, rng)
    for m in members:  # a cluster comes whole or not at all
        assert np.isin(m, idx).all() or not np.isin(m, idx).any()
    counts = cluster_counts(3, 50, rng)
    assert counts.shape == (50, 3) and (counts.sum(axis=1) == 3).all()


def test_verdict_says_plainly_when_nothing_separates():
    rows = [row("random-init", 0, 0.3), row("crl", 0, 0.3)]
    lines = verdicts(bootstrap_gaps(rows, n_boot=100), ["room_type"])
    assert lines == ["- room_type (balanced_accuracy): no method differs from random-init "
                     "(every 95% interval holds 0)."]


def test_a_rows_interval_holds_its_estimate_and_follows_the_houses():
    import numpy as np

    from crl_bench.probes.report import ProbeRow, row_intervals
    from crl_bench.probes.tasks import TaskResult

    rng = np.random.default_rng(0)
    target = rng.integers(0, 3, 200)
    houses = np.repeat(np.arange(20), 10)
    noisy = np.where(rng.random(200) < 0.6, target, (target + 1) % 3)
    row = ProbeRow("m", 0, "src", "small_cnn", {"room_type": TaskResult({}, "class", noisy, target, groups=houses)})
    lo, hi = row_intervals(row)["room_type"]
    point = row.results["room_type"].primary("room_type")
    assert lo < point < hi and 0.0 < hi - lo < 0.5
    perfect = ProbeRow("m", 0, "src", "small_cnn",
                       {"room_type": TaskResult({}, "class", target.copy(), target, groups=houses)})
    assert row_intervals(perfect)["room_type"] == (1.0, 1.0)  # exact: every resample scores every item right
