"""The episode schedule (which house and episode comes next), without an env."""

from __future__ import annotations

import pytest

from crl_bench.envs.schedule import EpisodeSchedule
from crl_bench.scenes.goal_fields import GoalFields
from crl_bench.tasks.explore import ExploreEnv
from crl_bench.tasks.pointnav import PointNavEnv


def schedule(cls=ExploreEnv, split="pretrain", mode="random", per_house=1, min_steps=0, houses=None):
    return EpisodeSchedule(cls, split, mode, houses, cls.EPISODE_DISTANCE_RANGE, per_house, min_steps,
                           GoalFields(cls.goal_cells, cls.AGENT_RADIUS))


def test_houses_kept_for_episodes_and_steps():
    s = schedule(per_house=2, min_steps=5, houses=list(range(6)))
    s.seed(0)
    first = s.next_episodes([0], 1, [])  # nothing loaded: a house is drawn
    loaded = [first[0].house_index]
    assert s.next_episodes([0], 1, loaded)[0].house_index == loaded[0]  # 1 of 2 episodes
    assert s.next_episodes([0], 1, loaded)[0].house_index == loaded[0]  # 2 episodes, but 0 of 5 steps
    for _ in range(5):
        s.count_step()
    drawn = {s.next_episodes([0], 1, loaded)[0].house_index for _ in range(1)}
    assert s.resets_in_house == 0 and s.steps_in_house == 0 and drawn <= set(range(6))


def test_partial_resets_keep_houses_and_seed_repeats():
    s = schedule(per_house=1, houses=[0, 1, 2, 3])
    s.seed(3)
    a = s.next_episodes([0, 1], 2, [])
    loaded = [e.house_index for e in a]
    assert [e.house_index for e in s.next_episodes([1], 2, loaded)] == [loaded[1]]
    s.seed(3)
    b = s.next_episodes([0, 1], 2, [])
    assert [(e.house_index, e.start_position) for e in a] == [(e.house_index, e.start_position) for e in b]


def test_fixed_episodes_by_index_and_errors():
    s = schedule(PointNavEnv, split="val", mode="fixed")
    ep = s.next_episodes([0], 1, [], episode_index=2)[0]
    assert ep is s.fixed[2]
    with pytest.raises(ValueError, match="out of range"):
        s.next_episodes([0], 1, [], episode_index=len(s.fixed))
    other = next(e for e in s.fixed if e.house_index != ep.house_index)
    with pytest.raises(ValueError, match="partial reset cannot change the house"):
        s.next_episodes([0], 2, [ep.house_index, ep.house_index], episode_index=s.fixed.index(other))


def test_state_dict_round_trip():
    s = schedule(houses=[0, 1, 2])
    s.seed(1)
    s.next_episodes([0], 1, [])
    saved = s.state_dict()
    a = s.next_episodes([0], 1, [0])
    s.load_state_dict(saved)
    b = s.next_episodes([0], 1, [0])
    assert a[0].start_position == b[0].start_position


@pytest.mark.parametrize("kwargs, match", [
    ({"split": "nope"}, "unknown split"), ({"mode": "both"}, "unknown episodes mode"),
    ({"split": "pretrain", "mode": "fixed"}, "no fixed episode set"), ({"per_house": 0}, "episodes_per_house"),
    ({"min_steps": -1}, "min_steps_per_house"), ({"houses": [10**6]}, "out of range"),
])
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        schedule(**kwargs)
