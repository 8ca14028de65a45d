"""Probe labels against hand-built views: an open floor with one wall and one object, and a real house."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from crl_bench.probes import labels as L
from crl_bench.scenes.house import HouseConfig, ObjectInstance, generate_house

RES = 0.05


def open_floor(wall_x: float | None = None, size=(6.0, 4.0)) -> SimpleNamespace:
    """A 6 m x 4 m free floor, optionally cut by a full-length wall 0.1 m thick at ``x = wall_x``,
    with one sofa centred at (4.5, 2.0)."""
    h, w = int(size[1] / RES), int(size[0] / RES)
    free = np.ones((h, w), dtype=bool)
    if wall_x is not None:
        free[:, int(wall_x / RES): int((wall_x + 0.1) / RES)] = False
    sofa = ObjectInstance(0, "sofa", 0, (4.5, 2.0), 0.0, (0.9, 0.45), 0.8, 1)
    return SimpleNamespace(free=free.copy(), wall_free=free, objects=[sofa], cache={}, config=HouseConfig(),
                           rooms=[])


def present(house, xy, heading, pitch=0.0) -> bool:
    return bool(L.visible_objects(house, xy, heading, pitch)[L.CATEGORIES.index("sofa")])


def test_object_in_front_is_present_behind_the_camera_is_not():
    house = open_floor()
    assert present(house, (1.0, 2.0), 0.0)  # looking at it from 3.5 m
    assert not present(house, (1.0, 2.0), math.pi)  # looking away
    assert not present(house, (1.0, 2.0), math.pi / 2)  # 90 degrees off: outside the 79-degree field of view
    assert present(house, (1.0, 2.0), math.radians(30))  # still within half the field of view of its far end
    assert not present(house, (1.0, 2.0), 0.0, pitch=math.radians(60))  # looking at the ceiling
    assert L.visible_objects(house, (1.0, 2.0), 0.0).sum() == 1  # nothing else is there


def test_object_behind_a_wall_is_not_present():
    house = open_floor(wall_x=2.5)
    assert not present(house, (1.0, 2.0), 0.0)
    assert present(house, (3.2, 2.0), 0.0)  # on the object's side of the wall


def test_far_and_tiny_objects_are_not_present():
    house = open_floor()
    assert not L.visible_objects(house, (1.0, 2.0), 0.0, max_distance=2.0).any()
    assert not L.visible_objects(house, (1.0, 2.0), 0.0, min_area=0.5).any()


def test_free_distance_to_a_wall_and_to_the_edge():
    house = open_floor(wall_x=3.0)
    d = L.free_distance(house, np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]), np.array([0.0, math.pi, math.pi / 2]))
    # not rounding: the ray is sampled every 2.5 cm, so a distance is known to one step
    assert d[0] == pytest.approx(2.0, abs=0.03)  # the wall starts at x = 3.0
    assert d[1] == pytest.approx(1.0, abs=0.03)  # the grid's edge counts as blocked
    assert d[2] == pytest.approx(3.0, abs=0.03)
    assert L.free_distance(house, np.array([[2.9, 0.5]]), np.array([0.0]))[0] < L.FREE_SPACE_EDGES[0]
    big = open_floor(size=(12.0, 4.0))
    assert L.free_distance(big, np.array([[0.5, 1.0]]), np.array([0.0]))[0] == L.FREE_SPACE_MAX
    assert L.free_space_bin([0.1, 0.7, 1.5, 3.0, 6.0]).tolist() == [0, 1, 2, 3, 4]


def test_real_house_room_types_and_furniture_in_its_room():
    house = generate_house("val", 0)
    for room in house.rooms:
        assert L.room_type_at(house, room.center) == L.ROOM_TYPES.index(room.type)
    assert L.room_type_at(house, (-5.0, -5.0)) == -1
    grid = house.grid(0.18)
    xy = grid.to_world(np.argwhere(grid.nav))
    sofa = next(o for o in house.objects if o.category == "sofa")
    room = next(r for r in house.rooms if r.id == sofa.room_id)
    x0, y0, x1, y1 = room.bounds
    d = np.linalg.norm(xy - np.array(sofa.position), axis=1)
    inside = (xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1) & (d > 1.5)
    cam = xy[np.nonzero(inside)[0][0]]
    toward = math.atan2(sofa.position[1] - cam[1], sofa.position[0] - cam[0])
    k = L.CATEGORIES.index("sofa")
    assert L.visible_objects(house, cam, toward)[k]  # across its own room, facing it
    assert not L.visible_objects(house, cam, toward + math.pi)[k]
