"""The downstream harness: `crl-bench run` end to end (smoke), evaluator vs metrics, SPL recomputed
from episodes.jsonl, aggregation, resumable sweeps, deterministic evaluation, named errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import shared_env
from tolerance import elementwise_atol

from crl_bench.checkpoint import CheckpointError, save_encoder
from crl_bench.harness.downstream import PolicyAgent, build_policy, eval_episode_indices
from crl_bench.harness.evaluate import (
    OracleAgent,
    RandomAgent,
    evaluate,
    recompute_softspl,
    recompute_spl,
    summarize,
    write_records,
)
from crl_bench.harness.run import Grid, run
from crl_bench.harness.tables import aggregate, find_cells, markdown_table
from crl_bench.models.encoders import make_encoder
from crl_bench.profiles import get_downstream_profile


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    table = run(Grid(["crl"], ["objectnav"], profile="smoke", out=out, progress=False))
    return out, table


def test_run_end_to_end_prints_the_table(smoke_run):
    out, table = smoke_run
    header = table.splitlines()[0]
    for col in ("objectnav SPL", "objectnav SoftSPL", "objectnav Success", "objectnav DistanceToGoal"):
        assert col in header
    row = [line for line in table.splitlines() if line.startswith("| crl |")][0]
    values = [float(v.split()[0]) for v in row.strip().strip("|").split("|")[1:]]
    assert len(values) == 4 and all(math.isfinite(v) for v in values)
    for name in ("results.md", "results.csv", "results.json", "training_curves.png"):
        assert (out / name).exists()
    cell = out / "cells" / "crl" / "objectnav" / "seed0"
    records = [json.loads(line) for line in open(cell / "episodes.jsonl")]
    assert len(records) == get_downstream_profile("smoke", "objectnav").eval_episodes
    for key in ("episode_id", "seed", "start_geodesic_distance", "positions", "actions", "success", "spl",
                "softspl", "distance_to_goal"):
        assert key in records[0]
    assert (out / "pretrain" / "crl-smoke" / "encoder" / "manifest.json").exists()


def test_evaluation_is_deterministic(smoke_run):
    out, _ = smoke_run
    cfg = get_downstream_profile("smoke", "objectnav", method="crl")
    policy = build_policy(cfg, out / "pretrain" / "crl-smoke" / "encoder")
    from crl_bench.checkpoint import load_state

    cell = out / "cells" / "crl" / "objectnav" / "seed0"
    policy.load_state_dict(load_state(cell / "policy.safetensors")[0]["policy"])
    env = shared_env("CRL-ObjectNav-v0", split="test", image_size=64, max_episode_steps=30)
    idx = eval_episode_indices(cfg)
    a = evaluate(env, PolicyAgent(policy, seed=0), idx, progress=False)
    b = evaluate(env, PolicyAgent(policy, seed=0), idx, progress=False)
    assert [r.actions for r in a] == [r.actions for r in b]
    assert summarize(a) == summarize(b)


def test_sweep_resumes_without_redoing_cells(smoke_run):
    out, _ = smoke_run
    first = out / "cells" / "crl" / "objectnav" / "seed0" / "cell.json"
    stamp = first.stat().st_mtime_ns
    run(Grid(["crl"], ["objectnav"], profile="smoke", seeds=2, out=out, progress=False))
    assert first.stat().st_mtime_ns == stamp  # the finished cell was not redone
    assert (out / "cells" / "crl" / "objectnav" / "seed1" / "cell.json").exists()
    cells = find_cells([out / "cells"])
    assert sorted(c["seed"] for c in cells) == [0, 1]
    assert "over 2 seed(s)" in markdown_table(cells)


def _assert_recomputes(rec: dict) -> None:
    """SPL and SoftSPL from the logged positions (float64) equal the env's (float32, its path length
    a norm and a sum per step): relative errors add over the steps, at SPL's scale of 1."""
    tol = elementwise_atol(5 * len(rec["positions"]) + 4, 1.0)
    assert abs(recompute_spl(rec) - rec["spl"]) < tol and abs(recompute_softspl(rec) - rec["softspl"]) < tol


def test_oracle_through_the_evaluator_on_test_episodes_and_spl_from_jsonl(tmp_path):
    env = shared_env("CRL-PointNav-v0", split="test")
    records = evaluate(env, OracleAgent(env), range(10), progress=False)
    s = summarize(records)
    assert s["success"] >= 0.95 and s["spl"] >= 0.8
    write_records(records, tmp_path / "episodes.jsonl")
    for line in open(tmp_path / "episodes.jsonl"):
        rec = json.loads(line)
        _assert_recomputes(rec)
        steps = np.linalg.norm(np.diff(np.asarray(rec["positions"]), axis=0), axis=1).sum()
        # the positions add up to the env's path length (float32, a norm and a sum a step)
        assert abs(steps - rec["path_length"]) < elementwise_atol(5 * len(rec["positions"]), max(steps, 1.0))
    rand = evaluate(env, RandomAgent(seed=1), range(10), progress=False)
    assert summarize(rand)["success"] <= 0.1
    write_records(rand, tmp_path / "random.jsonl")
    for line in open(tmp_path / "random.jsonl"):  # failures and partial progress recompute too
        _assert_recomputes(json.loads(line))


def test_aggregate_mean_and_standard_error():
    cells = [{"spl": 0.1, "softspl": 0.2, "success": 0.0, "distance_to_goal": 3.0},
             {"spl": 0.3, "softspl": 0.4, "success": 1.0, "distance_to_goal": 1.0}]
    agg = aggregate(cells)
    # float64 means and standard errors of a few hand-made numbers: approx's default (rel 1e-6)
    # is ~1e9 x their rounding; these approx checks need nothing more.
    assert agg["spl"]["mean"] == pytest.approx(0.2)
    assert agg["spl"]["se"] == pytest.approx(0.1)  # std(ddof=1) = 0.1414, / sqrt(2)
    assert agg["success"]["se"] == pytest.approx(0.5)
    assert agg["distance_to_goal"]["n"] == 2


def test_named_errors(tmp_path):
    with pytest.raises(ValueError, match="valid methods"):
        run(Grid(["magic"], ["objectnav"], profile="smoke", out=tmp_path, progress=False))
    with pytest.raises(ValueError, match="valid tasks"):
        run(Grid(["crl"], ["cooking"], profile="smoke", out=tmp_path, progress=False))
    save_encoder(tmp_path / "enc", make_encoder("small_cnn", 96), {"method": "crl"})
    cfg = get_downstream_profile("smoke", "objectnav", method="crl")
    with pytest.raises(CheckpointError, match="96px"):
        build_policy(cfg, tmp_path / "enc")
    (tmp_path / "enc" / "manifest.json").write_text("{not json")
    with pytest.raises(CheckpointError):
        build_policy(cfg, tmp_path / "enc")


def test_scratch_is_not_frozen():
    cfg = get_downstream_profile("smoke", "pointnav", method="scratch")
    policy = build_policy(cfg, None)
    assert any(p.requires_grad for p in policy.encoder.parameters())


def test_explore_run_reports_coverage(tmp_path):
    table = run(Grid(["random"], ["explore"], profile="smoke", out=tmp_path, progress=False))
    header = table.splitlines()[0]
    assert "explore Tiles" in header and "explore SeenShare" in header and "SPL" not in header
    cell_dir = tmp_path / "cells" / "random" / "explore" / "seed0"
    cell = json.loads((cell_dir / "cell.json").read_text())
    assert cell["endpoint_tiles"] >= 1 and "spl" not in cell
    records = [json.loads(line) for line in open(cell_dir / "episodes.jsonl")]
    for r in records:  # each step's end point adds at most one tile to the start's
        assert 1 <= r["endpoint_tiles"] <= 1 + r["steps"] and r["spl"] is None
    assert "random" in markdown_table(find_cells([tmp_path / "cells"]))
