"""Tests for crl_bench.augment: shapes, per-sample randomness, determinism, and identity wiring."""

from __future__ import annotations

import pytest
import torch
import torchvision.transforms.v2.functional as TF
from tolerance import assert_same_sum, elementwise_atol

from crl_bench.augment import (
    RandomShift,
    SimCLRAugment,
    SimCLRAugmentConfig,
    _colour_ops,
    to_float_chw,
    two_views,
)

IDENTITY = dict(crop_scale=(1.0, 1.0), crop_ratio=(1.0, 1.0), flip_prob=0.0, jitter_prob=0.0, grayscale_prob=0.0)


def _images(b: int = 4, h: int = 16, w: int = 16, seed: int = 0) -> torch.Tensor:
    return torch.rand(b, 3, h, w, generator=torch.Generator().manual_seed(seed))


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def test_shapes_dtype_range():
    x = _images(5, 16, 24)
    y = SimCLRAugment()(x, _gen())
    assert y.shape == (5, 3, 16, 16) and y.dtype == torch.float32
    assert y.min() >= 0.0 and y.max() <= 1.0
    y = SimCLRAugment(out_size=8)(x, _gen())
    assert y.shape == (5, 3, 8, 8)
    y = SimCLRAugment(SimCLRAugmentConfig(out_size=12))(x)
    assert y.shape == (5, 3, 12, 12)


def test_per_sample_parameters_differ():
    x = _images(1).expand(2, -1, -1, -1).contiguous()
    y = SimCLRAugment()(x, _gen(3))
    assert (y[0] - y[1]).abs().max() > 0.05  # different crops and colours, not rounding


def test_deterministic_with_seed():
    x = _images(8)
    aug = SimCLRAugment()
    a, b = aug(x, _gen(7)), aug(x, _gen(7))
    assert torch.equal(a, b)
    assert not torch.equal(a, aug(x, _gen(8)))
    v1, v2 = two_views(x, aug, _gen(7))
    assert torch.equal(v1, a) and not torch.equal(v1, v2)


def _grid_atol(x: torch.Tensor) -> float:
    """Rounding of the crop's ``affine_grid`` + bilinear ``grid_sample``: sampling coordinates of up
    to the image width, each off by a few operations' rounding, move a value in [0, 1] by at most
    that much (its neighbours differ by at most 1), plus the 4-term weighted sum (tests/tolerance.py)."""
    return elementwise_atol(8, max(x.shape[-2:])) + elementwise_atol(4, 1.0)


def test_identity_when_everything_off():
    x = _images(4, 16, 16)
    y = SimCLRAugment(SimCLRAugmentConfig(**IDENTITY))(x, _gen())
    torch.testing.assert_close(y, x, atol=_grid_atol(x), rtol=0)


def test_flip_only_equals_torch_flip():
    x = _images(4)
    y = SimCLRAugment(SimCLRAugmentConfig(**{**IDENTITY, "flip_prob": 1.0}))(x, _gen())
    torch.testing.assert_close(y, torch.flip(x, dims=[-1]), atol=_grid_atol(x), rtol=0)


def test_grayscale_gives_equal_channels():
    x = _images(4)
    y = SimCLRAugment(SimCLRAugmentConfig(**{**IDENTITY, "grayscale_prob": 1.0}))(x, _gen())
    assert torch.equal(y[:, 0], y[:, 1]) and torch.equal(y[:, 1], y[:, 2])  # exact: one gray channel, expanded
    lum = 0.299 * x[:, 0] + 0.587 * x[:, 1] + 0.114 * x[:, 2]
    torch.testing.assert_close(y[:, 0], lum, atol=_grid_atol(x) + elementwise_atol(5, 1.0), rtol=0)


def test_colour_jitter_changes_image():
    x = _images(4)
    y = SimCLRAugment(SimCLRAugmentConfig(**{**IDENTITY, "jitter_prob": 1.0}))(x, _gen())
    assert (y - x).abs().amax(dim=(1, 2, 3)).min() > 1e-2  # every sample changed
    assert y.min() >= 0.0 and y.max() <= 1.0


def test_colour_ops_match_torchvision():
    x = torch.cat([_images(3), torch.zeros(1, 3, 16, 16), torch.ones(1, 3, 16, 16)])
    x[0, :, :4] = x[0, 0, :4].unsqueeze(0)  # some gray pixels (undefined hue)
    b = x.shape[0]
    for op, fn, value in [
        (0, TF.adjust_brightness, 1.6),
        (1, TF.adjust_contrast, 0.4),
        (2, TF.adjust_saturation, 1.8),
        (3, TF.adjust_hue, -0.3),
        (3, TF.adjust_hue, 0.45),
    ]:
        factors = torch.tensor([1.0, 1.0, 1.0, 0.0]).repeat(b, 1)
        factors[:, op] = value
        y = _colour_ops(x, factors, [op])
        ref = fn(x, value)
        # Not rounding: torchvision's grayscale weights are 0.2989/0.587/0.114 (ours 0.299), so
        # contrast and saturation differ by 1e-4 x gray x |1 - factor| <= 1e-4 (factors 0.4 and
        # 1.8); 2e-4 bounds that plus the rounding of ~20 float32 operations (< 1e-5).
        torch.testing.assert_close(y, ref, atol=2e-4, rtol=0, msg=f"op {op} value {value}")
    # per-sample parameters: each sample gets its own hue shift
    factors = torch.tensor([[1.0, 1.0, 1.0, 0.1], [1.0, 1.0, 1.0, -0.2]])
    y = _colour_ops(x[:2], factors, [3])
    # the same RGB -> HSV -> RGB rotation written two ways: ~20 float32 operations on values in [0, 6]
    torch.testing.assert_close(y[1], TF.adjust_hue(x[1], -0.2), atol=elementwise_atol(20, 6.0), rtol=0)


def test_crop_boxes_follow_config():
    aug = SimCLRAugment(SimCLRAugmentConfig(crop_scale=(0.3, 0.6)))
    top, left, ch, cw = aug.sample_crops(2000, 64, 48, torch.empty(0), _gen())
    assert (top >= 0).all() and (left >= 0).all() and (top + ch <= 64).all() and (left + cw <= 48).all()
    frac = (ch * cw).float() / (64 * 48)
    assert frac.min() > 0.27 and frac.max() < 0.63  # rounding to whole pixels moves it slightly
    ratio = cw.float() / ch.float()
    assert ratio.min() > 0.7 and ratio.max() < 1.4
    assert len(set(top.tolist())) > 5 and len(set(left.tolist())) > 5


def test_uint8_hwc_matches_float_chw():
    u8 = torch.randint(0, 256, (4, 16, 16, 3), dtype=torch.uint8, generator=_gen())
    xf = u8.permute(0, 3, 1, 2).float() / 255.0
    aug = SimCLRAugment()
    assert torch.equal(to_float_chw(u8), xf)  # exact: the same division
    assert torch.equal(aug(u8, _gen(1)), aug(xf, _gen(1)))  # exact: the same values and draws
    # a channels-first view of HWC memory: the contrast op's mean over the 16 x 16 gray pixels may add
    # in another order (tests/tolerance.py)
    assert_same_sum(aug(u8.permute(0, 3, 1, 2), _gen(1)), aug(xf, _gen(1)), [16 * 16])


@pytest.mark.parametrize(
    "bad",
    [
        torch.rand(3, 16, 16),
        torch.rand(2, 4, 16, 16),
        torch.rand(2, 16, 16, 3),
        torch.zeros(2, 4, 16, 16, dtype=torch.uint8),
    ],
)
def test_bad_input_raises_with_shape(bad):
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)") as err:
        SimCLRAugment()(bad)
    assert str(tuple(bad.shape)) in str(err.value)


def test_bad_config_raises():
    with pytest.raises(ValueError):
        SimCLRAugmentConfig(crop_scale=(0.5, 0.2))
    with pytest.raises(ValueError):
        SimCLRAugmentConfig(jitter_strength=2.0)


def test_random_shift():
    x = torch.rand(6, 9, 20, 20, generator=_gen())  # any channel count: stacked frames
    y = RandomShift(pad=4)(x, _gen())
    assert y.shape == x.shape and y.dtype == x.dtype
    assert torch.equal(RandomShift(pad=4)(x, _gen()), y)
    assert not torch.equal(y, x)
    assert torch.equal(RandomShift(pad=0)(x, _gen()), x)
    u8 = (x * 255).to(torch.uint8)
    assert RandomShift(4)(u8, _gen()).dtype == torch.uint8
    # a shifted image is a window of the replicate-padded input
    padded = torch.nn.functional.pad(x, (4, 4, 4, 4), mode="replicate")
    windows = padded.unfold(2, 20, 1).unfold(3, 20, 1)  # (B, C, 9, 9, 20, 20)
    match = (windows == y[:, :, None, None]).all(dim=(1, 4, 5))  # (B, 9, 9)
    assert match.any(dim=(1, 2)).all()
