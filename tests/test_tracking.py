"""wandb logging, offline (no account, no network): one wandb run per run directory, resumed."""

from __future__ import annotations

import importlib.util

import pytest

from crl_bench import tracking
from crl_bench.pretrain import run_pretraining
from crl_bench.profiles import get_downstream_profile, get_profile


def test_pretraining_logs_offline_and_resume_continues_the_run(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    run_dir = tmp_path / "run"
    cfg = get_profile("smoke", method="random", wandb=True)
    run_pretraining(cfg, run_dir, progress=False, stop_after=1)
    run_pretraining(cfg, run_dir, resume=True, progress=False)
    runs = sorted((run_dir / "wandb").glob("offline-run-*"))
    assert runs and all(p.name.endswith(tracking.run_id(run_dir)) for p in runs)  # the same run id twice
    assert (run_dir / "encoder" / "manifest.json").is_file()


def test_a_missing_wandb_is_named_when_the_config_is_built(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "wandb" else real(name, *a))
    with pytest.raises(ValueError, match=r"crl-bench\[wandb\]"):
        get_profile("smoke", method="crl", wandb=True)
    with pytest.raises(ValueError, match=r"crl-bench\[wandb\]"):
        get_downstream_profile("smoke", "pointnav", wandb=True)
    get_profile("smoke", method="crl")  # without wandb nothing is checked
