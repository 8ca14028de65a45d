"""The committed episode sets: regeneration reproduces them, and every episode is valid."""

from __future__ import annotations

import numpy as np
import pytest

from crl_bench.envs.episodes import EPISODE_SET_SIZES, generate_episodes, load_episodes
from crl_bench.registry import task_class, task_names
from crl_bench.scenes.house import generate_house


@pytest.mark.parametrize("task", task_names())
@pytest.mark.parametrize("split", list(EPISODE_SET_SIZES))
def test_regeneration_matches_committed(task, split):
    cls = task_class(task)
    committed = load_episodes(task, split)
    _, per_house = EPISODE_SET_SIZES[split]
    fresh = generate_episodes(cls, split, n_houses=2, per_house=per_house)
    assert len(fresh) == 2 * per_house
    assert [e.__dict__ for e in fresh] == [e.__dict__ for e in committed[: len(fresh)]]


@pytest.mark.parametrize("task", task_names())
def test_episodes_valid(task):
    cls = task_class(task)
    eps = load_episodes(task, "val")
    n_houses, per_house = EPISODE_SET_SIZES["val"]
    assert len(eps) == n_houses * per_house
    assert len({e.episode_id for e in eps}) == len(eps)
    lo, hi = cls.EPISODE_DISTANCE_RANGE
    for e in eps[:20]:
        house = generate_house(e.split, e.house_index, cls.HOUSE_CONFIG)
        grid = house.grid(cls.AGENT_RADIUS)
        assert grid.is_navigable(np.array([e.start_position]))[0]
        if not cls.HAS_GOAL:
            assert e.goal == {} and e.start_geodesic_distance == 0.0 and e.reference_path == []
            continue
        d = grid.distance_field(cls.goal_cells(house, grid, e.goal))
        start = grid.to_cell(np.array(e.start_position))
        assert np.isfinite(d[start[0], start[1]])
        assert abs(d[start[0], start[1]] - e.start_geodesic_distance) < 1e-3
        assert lo <= e.start_geodesic_distance <= hi
        assert len(e.reference_path) >= 2
        path = np.array(e.reference_path)
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        assert length == pytest.approx(e.start_geodesic_distance, rel=0.05, abs=0.1)
