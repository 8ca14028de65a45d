"""Table 2's layout from imitation cells: rows (learner, method) with the controls, a column group
per split, mean (standard error) over seeds by tables.aggregate, the CSV and JSON forms."""

from __future__ import annotations

import csv
import io
import json

import pytest

from crl_bench.harness.il_tables import il_csv, il_groups, il_markdown, write_il_tables


def _cell(method, seed, spl, learner="bc", shuffled=None):
    splits = {s: {"episodes": 2, "spl": spl + d, "success": spl + d, "ndtw": 0.5, "sdtw": 0.1,
                  "oracle_success": 0.5, "path_length": 3.0, "distance_to_goal": 4.0}
              for s, d in (("val_seen", 0.1), ("val_unseen", 0.0))}
    cell = {"method": method, "task": "instructionnav", "learner": learner, "seed": seed, "splits": splits}
    if shuffled is not None:
        cell["shuffled"] = {s: {**m, "spl": shuffled} for s, m in splits.items()}
    return cell


CELLS = [_cell("crl", 0, 0.2, shuffled=0.0), _cell("crl", 1, 0.4, shuffled=0.1), _cell("blind", 0, 0.05),
         _cell("random-agent", 0, 0.0, learner="none"), _cell("crl", 0, 0.3, learner="dagger", shuffled=0.0)]


def test_rows_columns_and_mean_se():
    md = il_markdown(CELLS)
    lines = [line for line in md.splitlines() if line.startswith("| ")]
    header = lines[0]
    assert header.startswith("| learner | method | val_seen SPL | val_seen Success | val_seen nDTW")
    assert "val_unseen SDTW" in header and "val_unseen OracleSuccess" in header and "PathLength" not in header
    rows = [tuple(c.strip() for c in line.split("|")[1:3]) for line in lines[1:]]
    assert rows == [("-", "random-agent"), ("bc", "crl"), ("bc", "crl (shuffled)"), ("bc", "blind"),
                    ("dagger", "crl"), ("dagger", "crl (shuffled)")]
    crl_bc = lines[2].split("|")
    assert crl_bc[3].strip() == "0.400 (0.100)"  # val_seen SPL of seeds 0.3 and 0.5: mean (standard error)
    assert "over 1, 2 seed(s)" in md and "shuffled" in md


def test_groups_keep_splits_apart():
    groups = il_groups(CELLS)["instructionnav"]
    assert [m["spl"] for m in groups[("bc", "crl")]["val_unseen"]] == [0.2, 0.4]
    assert [m["spl"] for m in groups[("bc", "crl (shuffled)")]["val_seen"]] == [0.0, 0.1]


def test_csv_and_json(tmp_path):
    rows = list(csv.DictReader(io.StringIO(il_csv(CELLS))))
    row = next(r for r in rows if (r["learner"], r["method"], r["split"]) == ("bc", "crl", "val_unseen"))
    assert row["n_seeds"] == "2" and float(row["spl_mean"]) == pytest.approx(0.3)
    assert row["softspl_mean"] == ""  # InstructionNav cells have no SoftSPL
    paths = write_il_tables(CELLS, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["instructionnav/bc/crl/val_unseen"]["ndtw"]["mean"] == pytest.approx(0.5)
    assert paths["md"].read_text().startswith("**instructionnav**")
