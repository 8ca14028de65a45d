"""Every registered pretraining method end to end (smoke profile, real env), plus known-number
unit tests of the method-specific pieces, resume, NaN handling and bad checkpoints."""

from __future__ import annotations

import csv

import pytest
import torch
import torchvision
from tolerance import elementwise_atol

from crl_bench.checkpoint import CheckpointError, load_encoder
from crl_bench.methods import METHODS, method_class
from crl_bench.methods.atc import temporal_pairs
from crl_bench.methods.counts import Counts, count_bonus
from crl_bench.methods.rnd import RND
from crl_bench.methods.simclr import crl_reward
from crl_bench.pretrain import run_pretraining
from crl_bench.profiles import get_profile
from crl_bench.rl.trainer import CHECKPOINT, NonFiniteError


@pytest.fixture(scope="module")
def imagenet_weights(tmp_path_factory):
    """A torchvision ResNet-50 state_dict file (random weights: the loading code is what is tested)."""
    path = tmp_path_factory.mktemp("weights") / "resnet50.pth"
    torch.manual_seed(0)
    torch.save(torchvision.models.resnet50(weights=None).state_dict(), path)
    return path


@pytest.mark.parametrize("name", list(METHODS))
def test_smoke_run_writes_a_loadable_encoder(name, tmp_path, imagenet_weights):
    cfg = get_profile("smoke", method=name)
    summary = run_pretraining(cfg, tmp_path, weights=str(imagenet_weights) if name == "imagenet" else None,
                              progress=False)
    assert summary["encoder_dir"]
    encoder, manifest = load_encoder(tmp_path / "encoder")
    assert manifest["method"] == name
    assert manifest["frames_seen"] == (0 if name == "imagenet" else cfg.total_frames)
    x = torch.rand(2, 3, cfg.image_size, cfg.image_size)
    # identical outputs: re-export from a second load and compare with the first
    again, _ = load_encoder(tmp_path / "encoder")
    with torch.no_grad():
        assert torch.equal(encoder(x), again(x))
        assert torch.isfinite(encoder(x)).all()
    if name not in ("imagenet",):
        rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
        assert int(rows[-1]["frames"]) == cfg.total_frames
        assert all(float(r["fps"]) > 0 for r in rows)


def _episode_lengths(run_dir) -> list[float]:
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    return [float(r["episode_length"]) for r in rows if r.get("episode_length")]


def test_the_two_random_protocols(tmp_path):
    """``random`` walks the whole episode (no STOP); ``random-stop``, the CRL authors' random agent,
    draws STOP one step in six, which ends its episode."""
    walker = get_profile("smoke", method="random", total_frames=128, diagnostics=True)
    run_pretraining(walker, tmp_path / "walk", progress=False)
    run_pretraining(walker.replace(method="random-stop"), tmp_path / "stop", progress=False)
    assert set(_episode_lengths(tmp_path / "walk")) == {float(walker.max_episode_steps)}
    stop = _episode_lengths(tmp_path / "stop")
    assert sum(stop) / len(stop) < walker.max_episode_steps / 2  # ~6 steps on average (1 / P(STOP))
    share = {d: [float(r["act_STOP"]) for r in csv.DictReader(open(tmp_path / d / "metrics.csv"))]
             for d in ("walk", "stop")}
    assert set(share["walk"]) == {0.0} and 0.05 < sum(share["stop"]) / len(share["stop"]) < 0.35


def test_crl_reward_pairs_average_the_augmentation_noise():
    cfg = get_profile("smoke", method="crl")
    model = method_class("crl")(cfg, torch.device("cpu")).simclr.eval()
    x = torch.rand(64, 3, 64, 64, generator=torch.Generator().manual_seed(0))
    one = torch.stack([model.view_dissimilarity(x) for _ in range(6)])
    eight = torch.stack([model.view_dissimilarity(x, pairs=8) for _ in range(6)])
    # the spread over draws of a frame's reward shrinks ~sqrt(8) x; the mean stays
    assert float(eight.std(0).mean()) < 0.6 * float(one.std(0).mean())
    assert abs(float(eight.mean()) - float(one.mean())) < 3 * float(one.std(0).mean()) / 6 ** 0.5
    with pytest.raises(ValueError, match="crl_reward_pairs"):
        cfg.replace(crl_reward_pairs=0)


def test_unknown_method_names_choices():
    with pytest.raises(ValueError, match="valid methods: crl, random"):
        method_class("curiosity")
    with pytest.raises(ValueError, match="valid profiles"):
        get_profile("huge")


def test_imagenet_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="Nothing is downloaded"):
        run_pretraining(get_profile("smoke", method="imagenet"), tmp_path, weights=str(tmp_path / "nope.pth"))


def test_crl_reward_on_chosen_vectors():
    z1 = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.6, 0.8]])
    z2 = torch.tensor([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    # float32: normalisation, a 2-term dot product and a subtraction on unit vectors (tests/tolerance.py)
    torch.testing.assert_close(crl_reward(z1, z2), torch.tensor([1.0, 0.0, 0.4]), rtol=0, atol=elementwise_atol(8, 1.0))


def test_count_bonus_is_beta_over_sqrt_n():
    torch.testing.assert_close(count_bonus(torch.tensor([1, 4, 9, 16]), beta=0.5),  # a sqrt and a division
                               torch.tensor([0.5, 0.25, 0.5 / 3, 0.125]), rtol=0, atol=elementwise_atol(2, 0.5))
    m = Counts(get_profile("smoke", method="counts"), torch.device("cpu"))
    frame = torch.randint(0, 255, (1, 64, 64, 3), dtype=torch.uint8)
    bonuses = [float(m.intrinsic_reward(frame, torch.zeros(1, dtype=torch.bool))) for _ in range(4)]
    beta = m.cfg.counts_beta
    # float32 results of a sqrt and a division: within approx's default rel=1e-6 (17 u)
    assert bonuses == pytest.approx([beta, beta / 2**0.5, beta / 3**0.5, beta / 2])


def test_rnd_reward_falls_on_a_frame_seen_repeatedly():
    cfg = get_profile("smoke", method="rnd", rep_updates=20, rep_lr=1e-3)
    m = RND(cfg, torch.device("cpu"))
    frames = torch.randint(0, 255, (1, 1, 64, 64, 3), dtype=torch.uint8)
    m.observe_warmup(torch.randint(0, 255, (8, 64, 64, 3), dtype=torch.uint8))
    before = float(m.intrinsic_reward(frames[0], torch.zeros(1, dtype=torch.bool)))
    for _ in range(3):
        m.update(frames, torch.zeros(1, 1, dtype=torch.bool))
    after = float(m.intrinsic_reward(frames[0], torch.zeros(1, dtype=torch.bool)))
    assert after < 0.5 * before


def test_atc_positives_are_k_later_and_never_cross_an_episode():
    dones = torch.zeros(10, 2, dtype=torch.bool)
    dones[4, 0] = True  # env 0: episode ends after step 4 (frame 5 starts a new one)
    pairs = temporal_pairs(dones, k=3)
    assert (pairs[:, 2] - pairs[:, 0] == 3).all()
    env0 = {(int(t), int(tk)) for t, n, tk in pairs if n == 0}
    env1 = {(int(t), int(tk)) for t, n, tk in pairs if n == 1}
    assert env1 == {(t, t + 3) for t in range(7)}
    assert env0 == {(0, 3), (1, 4), (5, 8), (6, 9)}  # (2,5), (3,6), (4,7) would cross the boundary
    assert len(temporal_pairs(dones[:3], k=3)) == 0


def test_killed_run_resumes_to_the_same_frame_count(tmp_path):
    cfg = get_profile("smoke", method="crl", checkpoint_every=1)
    first = run_pretraining(cfg, tmp_path, progress=False, stop_after=2)  # "killed" after 2 updates
    assert not first["finished"] and first["frames"] == 2 * cfg.rollout_steps * cfg.num_envs
    resumed = run_pretraining(cfg, tmp_path, resume=True, progress=False)
    assert resumed["finished"] and resumed["frames"] == cfg.total_frames
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert [int(r["update"]) for r in rows] == list(range(1, len(rows) + 1))
    assert int(rows[-1]["frames"]) == cfg.total_frames


def test_nan_loss_stops_with_a_clear_error_and_keeps_the_checkpoint(tmp_path, monkeypatch):
    cfg = get_profile("smoke", method="crl", checkpoint_every=1)
    seen = {"frames": 0}
    original = METHODS["crl"].intrinsic_reward

    def poisoned(self, frames, dones):  # NaN rewards from the third rollout on
        seen["frames"] += len(frames)
        r = original(self, frames, dones)
        return r * float("nan") if seen["frames"] > 2 * cfg.rollout_steps * cfg.num_envs else r

    monkeypatch.setattr(METHODS["crl"], "intrinsic_reward", poisoned)
    with pytest.raises(NonFiniteError, match="last good checkpoint"):
        run_pretraining(cfg, tmp_path, progress=False)
    from crl_bench.checkpoint import load_state

    _, meta = load_state(tmp_path / CHECKPOINT)
    assert meta["update"] == 2


def test_corrupt_or_foreign_checkpoint_is_named(tmp_path):
    cfg = get_profile("smoke", method="random", checkpoint_every=1)
    run_pretraining(cfg, tmp_path, progress=False, stop_after=1)
    with pytest.raises(CheckpointError, match="method 'random'"):
        run_pretraining(cfg.replace(method="crl"), tmp_path, resume=True, progress=False)
    (tmp_path / CHECKPOINT).write_bytes(b"not a safetensors file")
    with pytest.raises(CheckpointError):
        run_pretraining(cfg, tmp_path, resume=True, progress=False)
