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
