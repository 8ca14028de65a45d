"""Tests for crl_bench.scenes.textures: shape, determinism, structure and seamless tiling."""

import numpy as np
import pytest
from scipy import ndimage

from crl_bench.scenes import textures as T

COLOR = (0.6, 0.45, 0.3)


def _wrap_ratio(img: np.ndarray, axis: int) -> float:
    """Step across the wrap seam divided by the largest step between neighbouring interior lines.

    A texture that tiles has a seam step like any other step (ratio <= ~1); a non-periodic image
    (gradient, smooth unwrapped noise) has a seam step far above its interior steps.
    """
    a = img[..., :3].astype(np.float64)
    a = np.moveaxis(a, axis, 0)
    steps = np.abs(np.diff(a, axis=0)).mean(axis=tuple(range(1, a.ndim)))
    seam = np.abs(a[0] - a[-1]).mean()
    return seam / (steps.max() + 1e-9)


def _tiles_ok(img: np.ndarray) -> bool:
    return _wrap_ratio(img, 0) <= 1.5 and _wrap_ratio(img, 1) <= 1.5


def test_family_tables():
    assert set(T.FLOOR_FAMILIES) | set(T.WALL_FAMILIES) | set(T.FURNITURE_FAMILIES) == set(T.TEXTURE_FAMILIES)
    for fam in ("wood_floor", "tiles", "carpet", "marble", "plaster", "stripes", "brick", "wallpaper_dots",
                "wood", "fabric", "metal", "ceramic", "plastic", "plain", "screen"):
        assert fam in T.TEXTURE_FAMILIES
        assert T.TILE_SIZE_M[fam] > 0
    rooms = ("bedroom", "bathroom", "kitchen", "living_room", "dining_room", "office", "hallway")
    assert set(T.FLOOR_FAMILIES_BY_ROOM) == set(rooms) == set(T.WALL_FAMILIES_BY_ROOM)
    for room in rooms:
        assert T.FLOOR_FAMILIES_BY_ROOM[room] and set(T.FLOOR_FAMILIES_BY_ROOM[room]) <= set(T.FLOOR_FAMILIES)
        assert set(T.WALL_FAMILIES_BY_ROOM[room]) <= set(T.TEXTURE_FAMILIES)
    assert "tiles" in T.FLOOR_FAMILIES_BY_ROOM["bathroom"]
    assert set(T.WALL_FAMILIES) <= set(T.TEXTURE_FAMILIES)


@pytest.mark.parametrize("family", T.TEXTURE_FAMILIES)
def test_shape_dtype_determinism(family):
    a = T.make_texture(family, 7, COLOR)
    assert a.shape == (64, 64, 4) and a.dtype == np.uint8
    assert (a[..., 3] == 255).all()
    np.testing.assert_array_equal(a, T.make_texture(family, 7, COLOR))
    b = T.make_texture(family, 8, COLOR)
    assert not np.array_equal(a, b)
    assert T.make_texture(family, 7, COLOR, size=32).shape == (32, 32, 4)


@pytest.mark.parametrize("family", T.TEXTURE_FAMILIES)
def test_visible_structure(family):
    img = T.make_texture(family, 3, COLOR).astype(np.float64)
    lum = img[..., :3].mean(axis=2)
    threshold = 0.5 if family == "plain" else 2.0
    assert lum.std() > threshold
    # the texture keeps the requested colour on average (not rounding: the pattern's own spread)
    np.testing.assert_allclose(img[..., :3].mean(axis=(0, 1)) / 255.0, COLOR, atol=0.15)


@pytest.mark.parametrize("family", T.TEXTURE_FAMILIES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tileable(family, seed):
    for color in (COLOR, (0.9, 0.9, 0.9), (0.1, 0.1, 0.12)):
        img = T.make_texture(family, seed, color)
        assert _tiles_ok(img), (family, seed, color, _wrap_ratio(img, 0), _wrap_ratio(img, 1))


def test_tiling_check_rejects_non_periodic_images():
    rng = np.random.default_rng(0)
    ramp = np.repeat(np.linspace(0, 255, 64)[None, :], 64, axis=0)
    smooth = ndimage.gaussian_filter(rng.normal(0, 1, (64, 64)), 4.0, mode="reflect")
    smooth = (smooth - smooth.min()) / np.ptp(smooth) * 255
    for gray in (ramp, smooth):
        img = np.repeat(gray[..., None], 4, axis=2).astype(np.uint8)
        assert not _tiles_ok(img)
    # the same smooth noise made periodic (wrap-around filter) passes
    periodic = ndimage.gaussian_filter(rng.normal(0, 1, (64, 64)), 4.0, mode="wrap")
    periodic = (periodic - periodic.min()) / np.ptp(periodic) * 255
    assert _tiles_ok(np.repeat(periodic[..., None], 4, axis=2).astype(np.uint8))


def test_families_differ():
    imgs = {f: T.make_texture(f, 0, COLOR).astype(np.float64) for f in T.TEXTURE_FAMILIES}
    names = list(imgs)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.abs(imgs[a] - imgs[b]).mean() > 0.5, (a, b)


def test_unknown_family_raises():
    with pytest.raises(ValueError) as e:
        T.make_texture("lava", 0, COLOR)
    for fam in T.TEXTURE_FAMILIES:
        assert fam in str(e.value)
