"""The ``crl-bench`` console commands that the other tests do not drive."""

from __future__ import annotations

import json

from crl_bench.cli import main
from crl_bench.harness.downstream import eval_episode_indices
from crl_bench.profiles import get_downstream_profile


def test_evaluate_on_a_profiles_episodes(tmp_path, capsys):
    assert main(["evaluate", "--task", "pointnav", "--agent", "random", "--profile", "smoke", "--seed", "1",
                 "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    cfg = get_downstream_profile("smoke", "pointnav")
    assert summary["split"] == cfg.eval_split and summary["episodes"] == len(eval_episode_indices(cfg))
    records = [json.loads(line) for line in open(tmp_path / "episodes.jsonl")]
    assert all(len(r["actions"]) <= cfg.max_episode_steps for r in records)
    assert "| pointnav | random | test |" in capsys.readouterr().out


def test_explore_has_no_oracle(capsys):
    assert main(["evaluate", "--task", "explore", "--agent", "oracle"]) == 2
    assert "no oracle" in capsys.readouterr().err


def test_pretrain_under_torchrun_two_workers(tmp_path):
    """`torchrun --nproc_per_node 2 -m crl_bench.cli pretrain`: real envs in both workers, one report."""
    import csv
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    env["OMP_NUM_THREADS"] = "1"
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                           "-m", "crl_bench.cli", "pretrain", "--method", "crl", "--profile", "smoke",
                           "--out", str(out)], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.count('"finished": true') == 1  # rank 0 reports, rank 1 does not
    assert (out / "encoder" / "encoder.safetensors").is_file()
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["frames"]) for r in rows] == [32, 64]  # 16 steps x 1 env x 2 workers per update
