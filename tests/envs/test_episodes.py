"""The committed episode sets: regeneration reproduces them, and every episode is valid."""

from __future__ import annotations

import numpy as np
import pytest

from crl_bench.envs.episodes import generate_episodes, load_episodes
from crl_bench.envs.oracle import goal_radius
from crl_bench.registry import task_class, task_names
from crl_bench.scenes.house import generate_house

SETS = [(task, split) for task in task_names() for split in task_class(task).EPISODE_SETS]


@pytest.mark.parametrize("task, split", SETS)
def test_regeneration_matches_committed(task, split):
    cls = task_class(task)
    committed = load_episodes(task, split)
    per_house = cls.EPISODE_SETS[split].per_house
    fresh = generate_episodes(cls, split, n_houses=2, per_house=per_house)
    assert len(fresh) == 2 * per_house
    assert [e.__dict__ for e in fresh] == [e.__dict__ for e in committed[: len(fresh)]]


@pytest.mark.parametrize("task", task_names())
def test_episodes_valid(task):
    cls = task_class(task)
    split = cls.VAL_SPLIT
    eps = load_episodes(task, split)
    spec = cls.EPISODE_SETS[split]
    assert len(eps) == spec.n_houses * spec.per_house
    assert len({e.episode_id for e in eps}) == len(eps)
    lo, hi = cls.EPISODE_DISTANCE_RANGE
    for e in eps[:20]:
        house = generate_house(cls.scene_split_of(e.split), e.house_index, cls.HOUSE_CONFIG)
        grid = house.grid(cls.AGENT_RADIUS)
        assert grid.is_navigable(np.array([e.start_position]))[0]
        if not cls.HAS_GOAL:
            assert e.goal == {} and e.start_geodesic_distance == 0.0 and e.reference_path == []
            continue
        d = grid.distance_field(cls.goal_cells(house, grid, e.goal))
        start = grid.to_cell(np.array(e.start_position))
        assert np.isfinite(d[start[0], start[1]])
        assert abs(d[start[0], start[1]] - e.start_geodesic_distance) < 1e-3  # the file rounds to 1e-4
        assert lo <= e.start_geodesic_distance <= hi
        assert len(e.reference_path) >= 2
        path = np.array(e.reference_path)
        assert np.array_equal(path[0], e.start_position)  # exact: the same position, rounded the same way
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        if cls.REFERENCE_PATH == "grid":  # the shortest path's turning points, start to goal
            # not rounding: a polyline through the path's turning points against the distance field's
            # geodesic, which cuts corners differently on the 5 cm grid
            assert length == pytest.approx(e.start_geodesic_distance, rel=0.05, abs=0.1)
        else:  # the oracle's positions: forward steps, from the start to within its goal radius
            steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
            # positions are rounded to 1e-3 m: a step's length moves by at most 2 x sqrt(2) x 5e-4
            assert np.allclose(steps, 0.25, rtol=0, atol=2 * np.sqrt(2) * 5e-4 + 1e-9)
            nudges = np.array([(dx, dy) for dx in (-5e-4, 0, 5e-4) for dy in (-5e-4, 0, 5e-4)])
            assert grid.is_navigable(path[:, None, :] + nudges[None]).any(axis=1).all()  # up to the rounding
            end = grid.to_cell(path[-1])
            assert d[end[0], end[1]] < goal_radius(cls) + 0.05
            assert e.start_geodesic_distance - goal_radius(cls) - 0.1 <= length <= 1.2 * e.start_geodesic_distance
