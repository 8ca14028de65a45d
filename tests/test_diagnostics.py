"""crl_bench.diagnostics: the per-step shares, pixel diversity and the reward profile, by hand;
and a real pretraining run logs every diagnostics column."""

from __future__ import annotations

import csv
import math

import numpy as np
import torch

from crl_bench.diagnostics import HELDOUT_FILE, RolloutDiagnostics, pixel_diversity, reward_profile
from crl_bench.embodiment import ACTION_NAMES
from crl_bench.methods import method_class
from crl_bench.pretrain import run_pretraining
from crl_bench.profiles import get_profile


def _frames(n, seed=0, size=16):
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (n, size, size, 3), dtype=torch.uint8, generator=g)


def test_rollout_shares_count_what_happened():
    d = RolloutDiagnostics(ACTION_NAMES)
    a, b = _frames(2), _frames(2, seed=1)
    done = torch.zeros(2, dtype=torch.bool)
    # step 1: env 0 moves forward and is blocked (frame unchanged), env 1 looks down at the limit
    d.step(torch.tensor([1, 5]), a, torch.stack([a[0], b[1]]), {"blocked": torch.tensor([True, False]),
           "pitch_at_limit": torch.tensor([False, True])}, done)
    # step 2: env 0 moves freely; env 1 ends its episode: the pre-reset info says blocked
    done = torch.tensor([False, True])
    d.step(torch.tensor([1, 1]), a, b, {"blocked": torch.tensor([False, False]),
           "pitch_at_limit": torch.tensor([False, False]),
           "final_info": {"blocked": torch.tensor([False, True])}}, done)
    s = d.summary()
    assert s["act_MOVE_FORWARD"] == 0.75 and s["act_LOOK_DOWN"] == 0.25 and s["act_STOP"] == 0.0
    assert s["same_frame"] == 0.25
    assert s["blocked_forward"] == 2 / 3
    assert s["pitch_at_limit"] == 0.25


def test_pixel_diversity_is_zero_for_one_repeated_frame():
    same = _frames(1).expand(40, -1, -1, -1)
    assert pixel_diversity(same) == 0.0
    mixed = _frames(40)
    assert pixel_diversity(mixed) > 0.01
    assert pixel_diversity(mixed, seed=3) == pixel_diversity(mixed, seed=3)


def test_reward_profile_separates_augmentation_noise_from_frame_spread():
    cfg = get_profile("smoke", method="crl", image_size=64)
    model = method_class("crl")(cfg, torch.device("cpu")).simclr
    before = {k: v.clone() for k, v in model.state_dict().items()}
    prof = reward_profile(model, _frames(12, size=64), draws=4)
    assert 0.0 <= prof["mean"] <= 2.0 and prof["aug_std"] > 0 and prof["frame_std"] > 0
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())  # never trains
    one = reward_profile(model, _frames(12, size=64), draws=1)
    assert one["aug_std"] == 0.0


def test_pretraining_logs_every_diagnostic(tmp_path):
    cfg = get_profile("smoke", method="random", diagnostics=True, total_frames=32)
    run_pretraining(cfg, tmp_path, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    for key in [f"act_{a}" for a in ACTION_NAMES] + ["same_frame", "pitch_at_limit", "pixel_diversity",
                                                     "crl_reward_rollout", "crl_reward_heldout",
                                                     "crl_reward_aug_std", "crl_reward_frame_std"]:
        vals = [float(r[key]) for r in rows]
        assert all(math.isfinite(v) for v in vals), key
    assert sum(float(rows[0][f"act_{a}"]) for a in ACTION_NAMES) == 1.0
    assert float(rows[0]["act_STOP"]) == 0.0  # a random walker never ends its episode by STOP
    assert float(rows[-1]["crl_reward_heldout"]) > 0
    with np.load(tmp_path / HELDOUT_FILE, allow_pickle=False) as f:
        assert f["frames"].shape == (64, cfg.image_size, cfg.image_size, 3)
        assert f["frames"].std() > 10  # rendered pictures, not a blank buffer
