"""Table 1's gap table: the reference row, bootstrap intervals over seeds and houses, CSV/JSON columns."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from crl_bench.cli import main
from crl_bench.harness.tables import bootstrap_gaps, csv_table, find_cells, house_of, markdown_table, write_tables

METRICS = ("success", "spl", "softspl", "distance_to_goal")


def write_cell(root, method, seed, task="objectnav", spl=None, houses=5, per_house=4, episodes=True):
    """A finished cell whose episodes' SPL are ``spl(house, k)``; cell.json holds their means."""
    d = root / "cells" / method / task / f"seed{seed}"
    d.mkdir(parents=True)
    recs = []
    for h in range(houses):
        for k in range(per_house):
            v = float(spl(h, k))
            recs.append({"episode_id": f"{task}-test-{h:04d}-{k:02d}", "success": float(v > 0), "spl": v,
                         "softspl": v, "distance_to_goal": 1.0 - v})
    if episodes:
        (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    cell = {"method": method, "task": task, "seed": seed,
            **{m: float(np.mean([r[m] for r in recs])) for m in METRICS}}
    (d / "cell.json").write_text(json.dumps(cell))
    return d


def test_house_of_episode_ids():
    assert house_of("objectnav-test-0003-01") == "0003"
    assert house_of("odd") == "odd"


def test_gap_to_scratch_with_intervals(tmp_path):
    for s in range(3):
        write_cell(tmp_path, "scratch", s, spl=lambda h, k, s=s: 0.1 + 0.01 * s)
        write_cell(tmp_path, "crl", s, spl=lambda h, k, s=s: 0.4 + 0.05 * (h % 2) + 0.01 * s)
        write_cell(tmp_path, "atc", s, spl=lambda h, k, s=s: 0.1 + 0.02 * ((h + s) % 2))
    cells = find_cells([tmp_path])
    gaps = bootstrap_gaps(cells, n_boot=300)
    assert ("scratch", "objectnav") not in gaps  # the reference row has no gap
    g = gaps[("crl", "objectnav")]["spl"]
    assert g["reference"] == "scratch" and g["houses"] == 5
    # float64 means and standard errors of a few hand-made numbers: approx's default (rel 1e-6)
    # is ~1e9 x their rounding; these approx checks need nothing more.
    assert g["gap"] == pytest.approx(0.3 + 0.05 * 2 / 5)
    assert 0 < g["lo"] < g["gap"] < g["hi"]
    a = gaps[("atc", "objectnav")]["spl"]
    assert a["lo"] <= a["gap"] <= a["hi"] and a["hi"] - a["lo"] < g["hi"] - g["lo"] + 0.1
    assert bootstrap_gaps(cells, n_boot=300) == gaps  # deterministic
    text = markdown_table(cells, gaps)
    first = text.split("\n\n")[0].splitlines()
    assert first[0] == ("| method | objectnav Success | objectnav SPL | objectnav SoftSPL "
                        "| objectnav DistanceToGoal |")
    assert "| gap to reference (95% CI) |" in text and "| scratch | reference |" in text
    assert "objectnav: scratch" in text
    rows = list(csv.DictReader(io.StringIO(csv_table(cells, gaps))))
    crl = next(r for r in rows if r["method"] == "crl")
    assert crl["gap_reference"] == "scratch" and float(crl["spl_gap_lo"]) > 0
    assert crl["spl_mean"] != "" and next(r for r in rows if r["method"] == "scratch")["spl_gap"] == ""
    paths = write_tables(cells, tmp_path / "out")
    data = json.loads(paths["json"].read_text())
    assert data["crl/objectnav"]["spl"]["gap_reference"] == "scratch"
    assert data["crl/objectnav"]["spl"]["mean"] == pytest.approx(crl_mean(cells, "crl"))
    assert "gap" not in data["scratch/objectnav"]["spl"]


def crl_mean(cells, method):
    return np.mean([c["spl"] for c in cells if c["method"] == method])


def test_episodes_widen_a_one_seed_interval_and_the_first_method_is_the_reference(tmp_path):
    write_cell(tmp_path / "a", "atc", 0, spl=lambda h, k: 0.2)
    write_cell(tmp_path / "a", "crl", 0, spl=lambda h, k: 0.2 + 0.3 * (h == 0))  # the gain: one house
    gaps = bootstrap_gaps(find_cells([tmp_path / "a"]), n_boot=300)
    g = gaps[("crl", "objectnav")]["spl"]
    assert g["reference"] == "atc" and g["lo"] <= 0 < g["hi"]  # house 0 may not be drawn
    write_cell(tmp_path / "b", "atc", 0, spl=lambda h, k: 0.2, episodes=False)
    write_cell(tmp_path / "b", "crl", 0, spl=lambda h, k: 0.2 + 0.3 * (h == 0), episodes=False)
    g = bootstrap_gaps(find_cells([tmp_path / "b"]), n_boot=50)[("crl", "objectnav")]["spl"]
    assert g["lo"] == pytest.approx(g["hi"]) == pytest.approx(0.06)  # without episodes: seeds only


def test_cli_table_writes_the_gap_table(tmp_path, capsys):
    for s in range(2):
        write_cell(tmp_path, "scratch", s, spl=lambda h, k: 0.1)
        write_cell(tmp_path, "crl", s, spl=lambda h, k: 0.3 + 0.01 * k)
    assert main(["table", "--runs", str(tmp_path), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "| gap to reference (95% CI) |" in out and "spl_gap_lo" in out
    crl = next(line for line in (tmp_path / "out" / "results.md").read_text().splitlines()
               if line.startswith("| crl | +0.000"))  # Success: both 1
    assert crl.split(" | ")[2].startswith("+0.215 [")  # SPL
