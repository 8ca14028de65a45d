"""House generation: determinism, disjoint splits, rooms, doors, connectivity, geodesics."""

from __future__ import annotations

import numpy as np
import pytest

from crl_bench.scenes.furniture import CATEGORIES
from crl_bench.scenes.geodesic import Grid, open_mask
from crl_bench.scenes.house import SPLITS, HouseConfig, check_split, generate_house, split_seed


def _fingerprint(h):
    return (h.size, [(r.type, r.bounds) for r in h.rooms], [(o.category, o.position) for o in h.objects])


def test_deterministic():
    a = generate_house.__wrapped__("val", 5, HouseConfig())
    b = generate_house.__wrapped__("val", 5, HouseConfig())
    assert _fingerprint(a) == _fingerprint(b)
    assert np.array_equal(a.free, b.free)


def test_splits_disjoint_and_different():
    seeds = {split: {tuple(split_seed(split, i).generate_state(4)) for i in range(50)} for split in SPLITS}
    for s1 in SPLITS:
        for s2 in SPLITS:
            if s1 < s2:
                assert not seeds[s1] & seeds[s2]
    prints = [_fingerprint(generate_house(s, 0)) for s in SPLITS]
    assert len({repr(p) for p in prints}) == len(SPLITS)


@pytest.mark.parametrize("index", range(6))
def test_rooms_doors_and_connectivity(index):
    cfg = HouseConfig()
    h = generate_house("train", index, cfg)
    assert cfg.min_rooms <= len(h.rooms) <= cfg.max_rooms
    assert len(h.doors) >= len(h.rooms) - 1
    grid = h.grid(0.18)
    # every room has reachable floor: the doors really connect the house
    for room in h.rooms:
        x0, y0, x1, y1 = room.bounds
        sub = grid.nav[int(y0 / grid.resolution):int(y1 / grid.resolution),
                       int(x0 / grid.resolution):int(x1 / grid.resolution)]
        assert sub.sum() > 0, f"room {room.id} ({room.type}) unreachable"
    # furniture is not navigable
    for obj in h.objects:
        assert not grid.is_navigable(np.array([obj.position]))[0]


def test_categories_and_room_types():
    seen, types = set(), set()
    for i in range(12):
        h = generate_house("pretrain", i)
        seen |= set(h.categories())
        types |= {r.type for r in h.rooms}
    assert len(seen) >= 12 and seen <= set(CATEGORIES)
    assert {"bedroom", "bathroom", "kitchen", "living_room"} <= types


def test_geodesic_matches_euclid_in_open_space_and_detours_around_walls():
    nav = np.ones((100, 100), dtype=bool)
    g = Grid(nav, (0.0, 0.0), 0.05)
    d = g.distance_field(np.array([[10, 10]]))
    for cell in ([10, 90], [90, 90], [60, 30]):
        euclid = np.hypot(cell[0] - 10, cell[1] - 10) * 0.05
        assert euclid - 1e-4 <= d[cell[0], cell[1]] <= euclid * 1.03
    nav[:, 50] = False
    nav[95:, 50] = True  # one gap at the top
    g = Grid(nav, (0.0, 0.0), 0.05)
    d = g.distance_field(np.array([[10, 10]]))
    assert d[10, 90] > 2 * 80 * 0.05  # must go around through the gap
    nav[95:, 50] = False
    d = Grid(nav, (0.0, 0.0), 0.05).distance_field(np.array([[10, 10]]))
    assert np.isinf(d[10, 90])


def test_limited_distance_field_is_the_full_field_up_to_the_limit():
    h = generate_house("train", 0)
    g = h.grid(0.18)
    src = np.argwhere(g.nav)[[0, len(np.argwhere(g.nav)) // 2]]
    full = g.distance_field(src)
    lim = g.distance_field(src, limit=2.0)
    finite = np.isfinite(lim)
    assert np.array_equal(lim[finite], full[finite])  # bit for bit
    assert finite[full < 2.0 - 1e-5].all() and (full[finite] <= 2.0 + 1e-5).all()  # float32 rounding
    assert 0 < finite.sum() < np.isfinite(full).sum()


def test_open_mask_removes_narrow_passages():
    m = np.zeros((40, 100), dtype=bool)
    m[:, :40] = True
    m[:, 60:] = True
    m[18:21, 40:60] = True  # a 3-cell (0.15 m) bridge
    opened = open_mask(m, 0.15, 0.05)
    assert opened[:, :40].all() and not opened[19, 50]


def test_bad_split_names_choices():
    with pytest.raises(ValueError, match="valid splits: pretrain, train, val, test"):
        check_split("dev")
    with pytest.raises(ValueError, match="out of range"):
        check_split("val", 10**6)
