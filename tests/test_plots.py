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


def _diag_run(path, method, seed_offset, n=10):
    path.mkdir()
    (path / "config.json").write_text(json.dumps({"method": method}))
    keys = ["update", "frames", "episode_tiles_visited", "episode_length", "crl_reward_rollout", "crl_reward_heldout",
            "same_frame", "act_MOVE_FORWARD", "blocked_forward"]
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for i in range(1, n + 1):
            w.writerow({"update": i, "frames": 100 * i, "episode_tiles_visited": i + seed_offset, "episode_length": 50,
                        "crl_reward_rollout": 0.1, "crl_reward_heldout": 0.2, "same_frame": 0.5,
                        "act_MOVE_FORWARD": 0.2, "blocked_forward": 0.5})


def test_diagnostics_plot_and_summary_over_seeds(tmp_path):
    from crl_bench.plots import exploration_summary, plot_diagnostics

    dirs = []
    for m, offsets in (("crl", (0, 2)), ("random", (5,))):
        for k, off in enumerate(offsets):
            dirs.append(tmp_path / f"{m}{k}")
            _diag_run(dirs[-1], m, off)
    assert plot_diagnostics(dirs, tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"
    text, numbers = exploration_summary(dirs)
    tiles = numbers["crl"]["episode_endpoint_tiles"]
    # last 20% of 1000 frames: updates 9 and 10 -> per seed 9.5 and 11.5; mean 10.5, se 1.0
    assert numbers["crl"]["runs"] == 2 and tiles["mean"] == 10.5 and abs(tiles["se"] - 1.0) < 1e-12
    assert numbers["random"]["episode_endpoint_tiles"]["mean"] == 14.5
    assert numbers["random"]["episode_endpoint_tiles"]["se"] is None  # one run: no standard error
    # per step, as if the episodes were 250 steps long: 250 / 50 x (9.5, 11.5) -> 52.5 (5.0)
    per_step = numbers["crl"]["tiles_per_250_steps"]
    assert per_step["mean"] == 52.5 and abs(per_step["se"] - 5.0) < 1e-12
    # forward moves that moved the agent: 0.2 x (1 - 0.5) x 50 = 5 per episode; tiles over them 1.9, 2.3
    # float64 means and standard errors of a few hand-made numbers: approx's default (rel 1e-6)
    # is ~1e9 x their rounding; these approx checks need nothing more.
    assert numbers["crl"]["forward_moves_per_episode"]["mean"] == pytest.approx(5.0)
    per_move = numbers["crl"]["tiles_per_forward_move"]
    assert per_move["mean"] == pytest.approx(2.1) and per_move["se"] == pytest.approx(0.2)
    assert "| crl | 2 |" in text and "10.500 (1.000)" in text
    assert "| random | 1 | 14.500 (–) | 50.000 (–) | 72.500 (–) | 5.000 (–) | 2.900 (–) |" in text


def test_forward_moves_are_counted_per_update(tmp_path):
    """Unblocked forward moves per episode come from each update's own shares: here 0.4 x (1 - 0.75)
    and 0.2 x (1 - 0.25) -> 0.125 of 40 steps = 5 moves (the window's means would give 0.3 x 0.5 = 6)."""
    from crl_bench.plots import exploration_summary

    path = tmp_path / "crl0"
    path.mkdir()
    (path / "config.json").write_text(json.dumps({"method": "crl"}))
    rows = [{"update": 1, "frames": 100, "act_MOVE_FORWARD": 0.4, "blocked_forward": 0.75},
            {"update": 2, "frames": 200, "act_MOVE_FORWARD": 0.2, "blocked_forward": 0.25}]
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["update", "frames", "episode_tiles_visited", "episode_length",
                                          "act_MOVE_FORWARD", "blocked_forward"])
        w.writeheader()
        w.writerows({**r, "episode_tiles_visited": 10, "episode_length": 40} for r in rows)
    _, numbers = exploration_summary([path], last_fraction=0.6)
    assert numbers["crl"]["forward_moves_per_episode"]["mean"] == pytest.approx(5.0)
    assert numbers["crl"]["tiles_per_forward_move"]["mean"] == pytest.approx(2.0)
    assert "moved_share" not in numbers["crl"]
