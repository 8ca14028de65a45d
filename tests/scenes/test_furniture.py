"""Tests for crl_bench.scenes.furniture: every category builds valid, bounded, deterministic geometry."""

import json

import numpy as np
import pytest
from tolerance import elementwise_atol

from crl_bench.scenes import furniture as F
from crl_bench.scenes import textures as T

REQUIRED = ("bed", "chair", "table", "sofa", "toilet", "tv", "plant", "sink", "fridge", "bathtub",
            "wardrobe", "bookshelf", "desk", "stove", "nightstand", "lamp")
SEEDS = range(8)


def _build(category, seed):
    return F.make_furniture(category, np.random.default_rng(seed))


def test_category_list():
    assert len(F.CATEGORIES) >= 14
    assert len(set(F.CATEGORIES)) == len(F.CATEGORIES)
    for name in REQUIRED:
        assert name in F.CATEGORIES
    assert F.ROOM_TYPES == (
        "bedroom", "bathroom", "kitchen", "living_room", "dining_room", "office", "hallway"
    )


def test_spec_file_is_the_source():
    with open(F.SPEC_PATH) as f:
        cats = json.load(f)["categories"]
    assert tuple(cats) == F.CATEGORIES
    for name, c in cats.items():
        for key in ("width", "depth", "height"):
            lo, hi = c["size"][key]
            assert 0 < lo <= hi, (name, key)
        assert c["material"] in T.FURNITURE_FAMILIES
        for rgb in c["colors"] + c.get("accent_colors", []):
            assert len(rgb) == 3 and all(0.0 <= v <= 1.0 for v in rgb)


@pytest.mark.parametrize("category", F.CATEGORIES)
def test_builds_valid_bounded_geometry(category):
    for seed in SEEDS:
        m = _build(category, seed)
        assert m.category == category
        assert m.parts
        hx, hy = m.half_extent
        assert hx > 0 and hy > 0 and m.height > 0
        ntri = 0
        for part in m.parts:
            mesh = part.mesh
            v, f, n, uv = mesh.vertices, mesh.faces, mesh.normals, mesh.uvs
            assert v.ndim == 2 and v.shape[1] == 3 and len(v) > 0
            assert f.ndim == 2 and f.shape[1] == 3 and len(f) > 0
            assert n.shape == v.shape and uv.shape == (len(v), 2)
            assert np.isfinite(v).all() and np.isfinite(n).all() and np.isfinite(uv).all()
            assert int(f.max()) < len(v)
            # unit normals rotated in float64 and stored as float32: a few roundings (tests/tolerance.py)
            np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=0, atol=elementwise_atol(8, 1.0))
            eps = elementwise_atol(4, max(hx, hy, m.height))  # float32 vertices placed by a few operations
            assert np.all(np.abs(v[:, 0]) <= hx + eps)
            assert np.all(np.abs(v[:, 1]) <= hy + eps)
            assert v[:, 2].min() >= -eps and v[:, 2].max() <= m.height + eps
            assert part.material in T.TEXTURE_FAMILIES
            assert len(part.color) == 4 and all(0.0 <= c <= 1.0 for c in part.color)
            ntri += len(f)
        assert ntri <= 400, (category, seed, ntri)
        # the model touches the floor and reaches its stated height
        allv = m.merged().vertices
        eps = elementwise_atol(4, m.height)
        assert abs(allv[:, 2].min()) < eps
        assert abs(allv[:, 2].max() - m.height) < eps


@pytest.mark.parametrize("category", F.CATEGORIES)
def test_deterministic(category):
    a, b = _build(category, 123), _build(category, 123)
    assert a.half_extent == b.half_extent and a.height == b.height
    assert len(a.parts) == len(b.parts)
    for pa, pb in zip(a.parts, b.parts, strict=True):
        assert pa.color == pb.color and pa.material == pb.material
        np.testing.assert_array_equal(pa.mesh.vertices, pb.mesh.vertices)
        np.testing.assert_array_equal(pa.mesh.faces, pb.mesh.faces)
        np.testing.assert_array_equal(pa.mesh.uvs, pb.mesh.uvs)


@pytest.mark.parametrize("category", F.CATEGORIES)
def test_sizes_and_colours_vary_with_seed(category):
    models = [_build(category, s) for s in range(6)]
    assert len({m.half_extent for m in models}) > 1
    assert len({m.parts[0].color for m in models}) > 1


def _signature(m):
    mats = tuple(sorted(p.material for p in m.parts))
    nv = sum(len(p.mesh.vertices) for p in m.parts)
    return (len(m.parts), nv, sum(len(p.mesh.faces) for p in m.parts), mats)


def test_distinct_categories_give_distinct_geometry():
    sigs = {c: _signature(_build(c, 0)) for c in F.CATEGORIES}
    assert len(set(sigs.values())) == len(sigs), sigs
    for i, a in enumerate(F.CATEGORIES):
        va = _build(a, 0).merged().vertices
        for b in F.CATEGORIES[i + 1:]:
            vb = _build(b, 0).merged().vertices
            assert va.shape != vb.shape or not np.allclose(va, vb)  # other furniture, not other rounding


def test_front_faces_minus_y():
    """Backs are at +y: the headboard / sofa back / toilet tank are the tall parts there."""
    for category in ("bed", "sofa", "chair", "toilet"):
        v = _build(category, 1).merged().vertices
        hy = np.abs(v[:, 1]).max()
        tall = v[v[:, 2] > 0.9 * v[:, 2].max()]
        assert tall[:, 1].mean() > 0.25 * hy, category
    tv = _build("tv", 1)
    screens = [p for p in tv.parts if p.material == "screen"]
    assert screens and np.mean(screens[0].color[:3]) < 0.2
    v = screens[0].mesh.vertices
    assert v[:, 1].max() < 0.0  # the screen sits in front (-y) of the stand's centre


def test_rooms():
    seen = set()
    for room in F.ROOM_TYPES:
        entries = F.categories_for_room(room)
        assert len(entries) >= 2, room
        for cat, lo, hi in entries:
            assert cat in F.CATEGORIES
            assert isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi
            seen.add(cat)
    assert seen == set(F.CATEGORIES)
    assert ("bed", 1, 1) in F.categories_for_room("bedroom")
    assert any(c == "toilet" for c, _, _ in F.categories_for_room("bathroom"))
    assert F.WALL_BACKED <= set(F.CATEGORIES) and "bed" in F.WALL_BACKED and "plant" not in F.WALL_BACKED


def test_unknown_names_raise():
    with pytest.raises(ValueError) as e:
        F.make_furniture("spaceship", np.random.default_rng(0))
    for name in REQUIRED:
        assert name in str(e.value)
    with pytest.raises(ValueError) as e:
        F.categories_for_room("garage")
    for room in F.ROOM_TYPES:
        assert room in str(e.value)


def test_category_spec_is_a_copy():
    s = F.category_spec("bed")
    s["size"]["width"][0] = -1.0
    assert F.category_spec("bed")["size"]["width"][0] > 0
