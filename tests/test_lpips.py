"""LPIPS from local weight files (random weights made here: the metric's properties, not its values)."""

from __future__ import annotations

import pytest
import torch
from torchvision.models import vgg16

from crl_bench.diagnostics import lpips_diversity
from crl_bench.lpips import CHANNELS, LPIPS


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    d = tmp_path_factory.mktemp("lpips")
    torch.manual_seed(0)
    torch.save({f"features.{k}": v for k, v in vgg16(weights=None).features.state_dict().items()}, d / "vgg16.pth")
    torch.save({f"lin{k}.model.1.weight": torch.rand(1, c, 1, 1) for k, c in enumerate(CHANNELS)}, d / "vgg.pth")
    return d / "vgg16.pth", d / "vgg.pth"


def test_distance_properties(weights):
    lp = LPIPS(*weights)
    g = torch.Generator().manual_seed(0)
    x, y = torch.rand(3, 3, 64, 64, generator=g), torch.rand(3, 3, 64, 64, generator=g)
    d = lp(x, y)
    assert d.shape == (3,) and (d > 0).all()
    # exact: each input goes through the network on its own, so d(x, x) subtracts equal bits and
    # d(y, x) squares the same differences negated
    assert torch.equal(lp(x, x), torch.zeros(3))
    assert torch.equal(d, lp(y, x))
    assert float(lp(x, x * 0.95 + 0.025).mean()) < float(d.mean())  # a slight change is nearer than another image


def test_rollout_diversity_and_named_errors(weights, tmp_path):
    lp = LPIPS(*weights)
    same = torch.full((8, 32, 32, 3), 100, dtype=torch.uint8)
    varied = torch.randint(0, 256, (8, 32, 32, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    # exact: equal frames, through the network in batches of the same shape
    assert lpips_diversity(lp, same) == 0.0 < lpips_diversity(lp, varied)
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        LPIPS(tmp_path / "missing.pth", weights[1])
    torch.save({"lin0.model.1.weight": torch.rand(1, 3, 1, 1)}, tmp_path / "bad.pth")
    with pytest.raises(ValueError, match="lin0.model.1.weight"):
        LPIPS(weights[0], tmp_path / "bad.pth")
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="weights_only"):
        LPIPS(tmp_path / "junk.pth", weights[1])


def test_config_checks_the_files():
    from crl_bench.profiles import get_profile

    with pytest.raises(ValueError, match="both"):
        get_profile("smoke", lpips_vgg_weights="x.pth")
    with pytest.raises(ValueError, match="no file"):
        get_profile("smoke", lpips_vgg_weights="x.pth", lpips_lin_weights="y.pth")


def test_pretraining_logs_lpips_diversity(weights, tmp_path):
    import csv

    from crl_bench.pretrain import run_pretraining
    from crl_bench.profiles import get_profile

    cfg = get_profile("smoke", method="random", diagnostics=True, lpips_vgg_weights=str(weights[0]),
                      lpips_lin_weights=str(weights[1]))
    run_pretraining(cfg, tmp_path / "run", progress=False, stop_after=1)
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert float(rows[0]["lpips_diversity"]) > 0 and float(rows[0]["pixel_diversity"]) > 0
