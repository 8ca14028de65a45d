"""DD-PPO through torchrun: 2 CPU workers over gloo keep identical weights while seeing different data."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch
from safetensors.torch import load_file

from crl_bench.rl import distributed


def test_single_process_helpers_are_no_ops():
    ctx = distributed.context()
    assert not ctx.enabled and ctx.is_main and distributed.worker_seed(5) == 5
    p = torch.nn.Parameter(torch.ones(3))
    p.grad = torch.full((3,), 2.0)
    distributed.average_gradients([p])
    distributed.broadcast_module(torch.nn.Linear(2, 2))
    distributed.barrier()
    assert torch.equal(p.grad, torch.full((3,), 2.0))


def test_two_gloo_workers_stay_identical(tmp_path):
    worker = Path(__file__).with_name("ddp_worker.py")
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    env["OMP_NUM_THREADS"] = "1"
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                           str(worker), str(tmp_path)], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r0, r1 = (load_file(str(tmp_path / f"rank{r}.safetensors")) for r in (0, 1))
    digest0, frames0, changed0, world0 = r0["meta"].tolist()
    digest1, frames1, _, _ = r1["meta"].tolist()
    assert world0 == 2 and frames0 == frames1 == 3 * 8 * 2 * 2  # frames count over both workers
    assert digest0 != digest1, "the workers must collect different data (per-worker seeds)"
    assert changed0 == 1.0, "training must move the weights"
    keys = [k for k in r0 if k != "meta"]
    assert any(k.startswith("rep.") for k in keys) and any(k.startswith("policy.") for k in keys)
    for k in keys:  # policy and representation: averaged gradients -> identical steps
        assert torch.equal(r0[k], r1[k]), f"{k} differs between workers"
    assert (tmp_path / "run" / "metrics.csv").exists() and len(
        (tmp_path / "run" / "metrics.csv").read_text().splitlines()) == 1 + 3  # rank 0 writes, once per update
