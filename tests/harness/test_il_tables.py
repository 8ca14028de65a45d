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
    lines = [line for line in md.split("**Gaps")[0].splitlines() if line.startswith("| ")]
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
    # float64 means and standard errors of a few hand-made numbers: approx's default (rel 1e-6)
    # is ~1e9 x their rounding; these approx checks need nothing more.
    assert row["n_seeds"] == "2" and float(row["spl_mean"]) == pytest.approx(0.3)
    assert row["softspl_mean"] == ""  # InstructionNav cells have no SoftSPL
    paths = write_il_tables(CELLS, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["instructionnav/bc/crl/val_unseen"]["ndtw"]["mean"] == pytest.approx(0.5)
    assert paths["md"].read_text().startswith("**instructionnav**")


def test_gaps_to_the_controls():
    """Trained minus shuffled is paired per seed (the same cells); minus blind combines the rows' SEs;
    scratch sorts first among the encoders, the controls after them."""
    from crl_bench.harness.il_tables import il_gaps

    gaps = il_gaps(CELLS)
    shuffled = gaps["instructionnav/bc/crl/val_unseen/shuffled"]["spl"]
    assert shuffled["mean"] == pytest.approx(0.25) and shuffled["se"] == pytest.approx(0.05)  # 0.2, 0.3
    blind = gaps["instructionnav/bc/crl/val_unseen/blind"]["spl"]
    assert blind["mean"] == pytest.approx(0.3 - 0.05) and blind["n"] == 1
    assert blind["se"] != blind["se"]  # one blind seed: no standard error
    assert "instructionnav/dagger/crl/val_unseen/blind" not in gaps  # no dagger blind row
    assert not any(k.startswith("instructionnav/bc/blind/") for k in gaps)
    md = il_markdown(CELLS + [_cell("scratch", 0, 0.1, shuffled=0.0)])
    assert "**Gaps to the controls**" in md and "| SPL - shuffled |" in md
    rows = [tuple(c.strip() for c in line.split("|")[1:3]) for line in md.split("**Gaps")[0].splitlines()
            if line.startswith("| ") and "learner" not in line]
    assert rows.index(("bc", "scratch")) < rows.index(("bc", "crl")) < rows.index(("bc", "blind"))
    gap_row = next(line for line in md.splitlines() if line.startswith("| instructionnav | bc | crl | val_unseen |"))
    assert "0.250 (0.050)" in gap_row
