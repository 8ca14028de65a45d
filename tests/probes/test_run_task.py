"""``crl-bench run --task probe`` end to end at the smoke profile on the tiny probe data: encoders
pretrained per pretraining seed, one cell per (method, seed), the random-init floor, resume, table."""

from __future__ import annotations

import json

import pytest
from tiny import tiny_data

from crl_bench.cli import main
from crl_bench.harness.run import Grid, run
from crl_bench.harness.tables import find_cells


@pytest.fixture(scope="module")
def probe_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("probe_run")
    data_dir, _ = tiny_data()
    table = run(Grid(["crl"], ["probe"], profile="smoke", out=out, progress=False, pretrain_seeds=2,
                     probe_data=data_dir, random_init_seeds=2, n_boot=50))
    return out, data_dir, table


def test_probe_task_cells_encoders_and_table(probe_run):
    out, data_dir, table = probe_run
    assert "| random-init | 2 |" in table and "| crl | 2 |" in table and "gap to random-init" in table
    for method in ("crl", "random-init"):
        for k in (0, 1):
            cell = json.loads((out / "cells" / method / "probe" / f"seed{k}" / "cell.json").read_text())
            assert cell["task"] == "probe" and cell["seed"] == k and cell["method"] == method
            assert set(cell["results"]) == {"room_type", "objects", "free_space", "same_place"}
            assert cell["data"]["dir"] == str(data_dir)
    seeds = [json.loads((out / "pretrain" / d / "encoder" / "manifest.json").read_text())["config"]["seed"]
             for d in ("crl-smoke", "crl-smoke-s1")]  # seed 0 is the downstream cells' encoder
    assert seeds == [0, 1]
    data = json.loads((out / "probe_results.json").read_text())
    assert data["gaps"]["crl"]["room_type"]["unit"] == "house"
    assert data["aggregate"]["crl"]["room_type"]["balanced_accuracy"]["n"] == 2
    assert (out / "probe_results.md").read_text().startswith("| method |")
    assert find_cells([out]) == []  # probe cells are not downstream cells


def test_probe_task_resumes_and_table_rebuilds_it(probe_run, capsys):
    out, data_dir, table = probe_run
    stamps = {p: p.stat().st_mtime_ns for p in (out / "cells").rglob("cell.json")}
    assert len(stamps) == 4
    rc = main(["run", "--method", "crl", "--task", "probe", "--profile", "smoke", "--out", str(out),
               "--pretrain-seeds", "2", "--probe-data", str(data_dir)])
    assert rc == 0
    assert {p: p.stat().st_mtime_ns for p in (out / "cells").rglob("cell.json") if p in stamps} == stamps
    assert "probe_results" in capsys.readouterr().out
    assert main(["table", "--runs", str(out), "--bootstrap", "50"]) == 0
    printed = capsys.readouterr().out
    assert "| crl | 2 |" in printed and "| random-init | 3 |" in printed  # the CLI's floor has 3 seeds


def test_probe_task_named_errors(tmp_path):
    with pytest.raises(ValueError, match="--pretrain-seeds"):
        run(Grid(["crl"], ["probe"], profile="smoke", seeds=2, out=tmp_path, progress=False))
    with pytest.raises(ValueError, match="scratch has no pretrained encoder"):
        run(Grid(["scratch"], ["probe"], profile="smoke", out=tmp_path, progress=False))
    with pytest.raises(ValueError, match="valid tasks: .*probe"):
        run(Grid(["crl"], ["probes"], profile="smoke", out=tmp_path, progress=False))
