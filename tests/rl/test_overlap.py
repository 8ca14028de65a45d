"""The representation step run in a second thread (``overlap_representation``) changes nothing but
the timing: the same metrics, the same weights as in sequence (fake env: the trainer's interface)."""

from __future__ import annotations

import csv

import pytest
import torch
from ddp_worker import SIZE, NoiseEnv

from crl_bench.methods import method_class
from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import ActorCritic
from crl_bench.profiles import get_profile
from crl_bench.rl.pretraining import pretraining_trainer


class ExploreNoise(NoiseEnv):
    """NoiseEnv named as the exploration task (random actions ask the task whether STOP ends it)."""

    task = "explore"


TIMING = {"fps", "collect_s", "learn_s", "env_s", "render_s", "simulate_s", "reward_s", "reward_wait_s", "rep_s",
          "rep_wait_s"}


def _run(method_name: str, overlap: bool, run_dir, checkpoint_every: int = 100):
    torch.manual_seed(0)
    cfg = get_profile("smoke", method=method_name, num_envs=2, rollout_steps=8, total_frames=5 * 8 * 2,
                      rep_batch_size=8, checkpoint_every=checkpoint_every, overlap_representation=overlap)
    method = method_class(method_name)(cfg, torch.device("cpu"))
    policy = (ActorCritic(make_encoder("small_cnn", SIZE), None, hidden_size=16) if method.uses_policy else None)
    trainer = pretraining_trainer(cfg, ExploreNoise(2), policy, method, run_dir, device=torch.device("cpu"))
    assert trainer.overlapping == (overlap and method_name != "counts")
    trainer.train(progress=False)
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    weights = {f"{name}.{k}": v.clone() for name, m in method.modules().items() for k, v in m.state_dict().items()}
    if policy is not None:
        weights.update({f"policy.{k}": v.clone() for k, v in policy.state_dict().items()})
    return rows, weights


@pytest.mark.parametrize("method_name", ["crl", "random", "atc", "counts"])
def test_overlap_gives_the_sequential_run(method_name, tmp_path):
    seq_rows, seq_w = _run(method_name, False, tmp_path / "seq")
    ovl_rows, ovl_w = _run(method_name, True, tmp_path / "ovl")
    assert [r["update"] for r in ovl_rows] == [str(k) for k in range(1, 6)]  # every row once, in order
    assert set(ovl_rows[0]) == set(seq_rows[0])
    for a, b in zip(seq_rows, ovl_rows):
        assert {k: v for k, v in a.items() if k not in TIMING} == {k: v for k, v in b.items() if k not in TIMING}
    assert seq_w.keys() == ovl_w.keys()
    assert all(torch.equal(seq_w[k], ovl_w[k]) for k in seq_w)
    if method_name != "random":  # the representation really trained (the comparison is not vacuous)
        assert any(r.get("contrastive_loss") for r in ovl_rows)


def test_overlap_resumes_from_its_checkpoint(tmp_path):
    """A run stopped after a checkpoint update and resumed ends where an uninterrupted one does."""
    full_rows, full_w = _run("crl", True, tmp_path / "full", checkpoint_every=2)
    torch.manual_seed(0)
    cfg = get_profile("smoke", method="crl", num_envs=2, rollout_steps=8, total_frames=5 * 8 * 2, rep_batch_size=8,
                      checkpoint_every=2, overlap_representation=True)

    def trainer():
        method = method_class("crl")(cfg, torch.device("cpu"))
        policy = ActorCritic(make_encoder("small_cnn", SIZE), None, hidden_size=16)
        run = pretraining_trainer(cfg, ExploreNoise(2), policy, method, tmp_path / "cut", device=torch.device("cpu"))
        return run, method

    first, _ = trainer()
    assert first.train(progress=False, stop_after=3)["updates"] == 3  # killed after update 3 (checkpoint at 2)
    second, method = trainer()
    second.train(resume=True, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "cut" / "metrics.csv")))
    assert [r["update"] for r in rows] == [str(k) for k in range(1, 6)]
    assert rows[-1]["frames"] == full_rows[-1]["frames"]
    assert all(torch.isfinite(v).all() for v in method.simclr.state_dict().values() if v.is_floating_point())
