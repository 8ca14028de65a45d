"""Tests for crl_bench.models.encoders, parametrised over the live encoder registry."""

from __future__ import annotations

import pytest
import torch
import torch.nn as nn
from tolerance import assert_same_sum, layer_fan_ins, rounding_gap

from crl_bench.models.encoders import ENCODERS, ProjectionHead, group_norm, make_encoder

KNOWN_DIMS = {"resnet50_gn": 2048, "resnet18_gn": 512, "small_cnn": 256, "resnet50": 2048}
IN_SIZE = 64
_CACHE: dict[str, nn.Module] = {}


def _encoder(name: str) -> nn.Module:
    """One instance per registry entry for the whole module (ResNet50 takes a while to build)."""
    if name not in _CACHE:
        torch.manual_seed(0)
        _CACHE[name] = make_encoder(name, IN_SIZE).eval()
    return _CACHE[name]


@pytest.mark.parametrize("name", sorted(ENCODERS))
def test_output_shape_and_feature_dim(name):
    enc = _encoder(name)
    assert enc.architecture == name and enc.in_size == IN_SIZE
    if name in KNOWN_DIMS:
        assert enc.feature_dim == KNOWN_DIMS[name]
    with torch.no_grad():
        out = enc(torch.rand(1, 3, IN_SIZE, IN_SIZE))
    assert out.shape == (1, enc.feature_dim)
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("name", sorted(ENCODERS))
def test_no_batchnorm_and_normalisation_buffers(name):
    enc = _encoder(name)
    has_bn = any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in enc.modules())
    assert has_bn == (name == "resnet50")  # only the ImageNet-weights layout keeps BatchNorm
    if name.endswith("_gn"):
        assert any(isinstance(m, nn.GroupNorm) for m in enc.modules())
    sd = enc.state_dict()
    assert sd["mean"].shape == (1, 3, 1, 1) and sd["std"].shape == (1, 3, 1, 1)
    if name.startswith("resnet"):
        # exact: the buffers are float32 of the same constants
        assert torch.equal(sd["mean"].flatten(), torch.tensor([0.485, 0.456, 0.406]))
    if name == "small_cnn":
        assert torch.equal(sd["std"].flatten(), torch.full((3,), 0.5))


@pytest.mark.parametrize("name", sorted(ENCODERS))
@pytest.mark.parametrize(
    "bad",
    [
        torch.rand(3, IN_SIZE, IN_SIZE),  # no batch dim
        torch.rand(1, 1, IN_SIZE, IN_SIZE),  # grey
        torch.rand(1, IN_SIZE, IN_SIZE, 3),  # channels last
        torch.rand(1, 3, 16, 16),  # too small for every encoder
        torch.zeros(1, 3, IN_SIZE, IN_SIZE, dtype=torch.uint8),  # not float
    ],
    ids=["3d", "1ch", "nhwc", "tiny", "uint8"],
)
def test_bad_input_raises_naming_expected_shape(name, bad):
    with pytest.raises(ValueError, match=r"\(B, 3, "):
        _encoder(name)(bad)


def test_small_cnn_requires_its_in_size_and_resnets_accept_other_sizes():
    with pytest.raises(ValueError, match=r"\(B, 3, 64, 64\)"):
        _encoder("small_cnn")(torch.rand(1, 3, 128, 128))
    with torch.no_grad():
        assert _encoder("resnet18_gn")(torch.rand(1, 3, 96, 80)).shape == (1, 512)
        assert make_encoder("small_cnn", 128)(torch.rand(2, 3, 128, 128)).shape == (2, 256)
    with pytest.raises(ValueError, match="in_size"):
        make_encoder("small_cnn", 16)


def _batch_gap(enc: nn.Module, x: torch.Tensor) -> tuple[float, float]:
    """The largest difference between an image's features in a batch of 3 and alone, and the
    tolerance float32 summation order allows for this encoder (tests/tolerance.py)."""
    with torch.no_grad():
        in_batch, alone = enc(x)[1:2], enc(x[1:2])
    return rounding_gap(in_batch, alone, layer_fan_ins(enc))


@pytest.mark.parametrize("name", [n for n in sorted(ENCODERS) if n != "resnet50_gn"])
def test_features_do_not_depend_on_the_batch(name):
    # CPU convolutions pick their blocking by batch size and vector width, so an image's features
    # alone and in a batch differ by float32 rounding (up to 9e-5 for ResNet50 on AVX-512): the
    # tolerance is derived from the layers' fan-ins and the feature scale, not picked.
    enc = _encoder(name)
    for seed in range(3):
        gap, atol = _batch_gap(enc, torch.rand(3, 3, IN_SIZE, IN_SIZE, generator=torch.Generator().manual_seed(seed)))
        assert gap <= atol, f"{name}: features depend on the batch ({gap:.3g} > rounding bound {atol:.3g})"


def test_batch_check_catches_batchnorm_in_training_mode():
    # The check above must fail on a real batch dependence: ResNet50's BatchNorm in training mode
    # normalises with the batch's own statistics.
    torch.manual_seed(0)
    enc = make_encoder("resnet50", IN_SIZE).train()
    gap, atol = _batch_gap(enc, torch.rand(3, 3, IN_SIZE, IN_SIZE, generator=torch.Generator().manual_seed(0)))
    assert gap > 5 * atol, (gap, atol)


def test_unknown_encoder_lists_valid_names():
    with pytest.raises(ValueError, match="small_cnn") as info:
        make_encoder("vit_huge", 64)
    assert all(name in str(info.value) for name in ENCODERS)


def test_group_norm_groups():
    assert group_norm(64).num_groups == 32
    assert group_norm(48).num_groups == 24
    assert group_norm(8).num_groups == 8


def test_projection_head_unit_norm():
    head = ProjectionHead(512)
    z = head(torch.randn(5, 512))
    assert z.shape == (5, 128)
    assert_same_sum(z.norm(dim=1), torch.ones(5), [128, 128])  # F.normalize sums 128 squares; norm() sums them again
    assert ProjectionHead(32, hidden=16, out=8)(torch.randn(2, 32)).shape == (2, 8)


@pytest.mark.parametrize("name", ["small_cnn", "resnet18_gn"])
def test_spatial_map_is_what_the_pooled_feature_is_computed_from(name):
    torch.manual_seed(0)
    enc = make_encoder(name, 64).eval()
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        m = enc.spatial_map(x)
        assert m.ndim == 4 and m.flatten(1).shape[1] == enc.spatial_dim()
        if name == "small_cnn":
            pooled = torch.relu(enc.fc(torch.nn.functional.adaptive_avg_pool2d(m, 4).flatten(1)))
        else:
            pooled = m.mean(dim=(2, 3))
        assert_same_sum(pooled, enc(x), layer_fan_ins(enc))
