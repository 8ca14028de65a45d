"""Exploration curves from run directories."""

from __future__ import annotations

import csv
import json

import pytest

from crl_bench.plots import plot_exploration, read_metrics


def _run(path, method, rows):
    path.mkdir()
    (path / "config.json").write_text(json.dumps({"method": method}))
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["update", "frames", "episode_tiles_visited", "contrastive_loss"])
        w.writeheader()
        w.writerows(rows)


def test_plot_exploration_writes_png(tmp_path):
    _run(tmp_path / "a", "crl", [{"update": i, "frames": 100 * i, "episode_tiles_visited": 10 + i,
                                  "contrastive_loss": 4 - 0.1 * i} for i in range(1, 6)])
    _run(tmp_path / "b", "random", [{"update": 1, "frames": 100, "episode_tiles_visited": "",
                                     "contrastive_loss": 3.9}])
    out = plot_exploration([tmp_path / "a", tmp_path / "b"], tmp_path / "fig.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert read_metrics(tmp_path / "a")[0] == "crl"


def test_not_a_run_dir(tmp_path):
    with pytest.raises(FileNotFoundError, match="run directory"):
        read_metrics(tmp_path)
