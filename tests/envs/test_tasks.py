"""Every registered task, generated from the registry: API, determinism, metrics, oracle, walls.

These drive real ManiSkill envs rendering real pixels through SAPIEN (lavapipe on CPU).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import shared_env
from tolerance import elementwise_atol

from crl_bench.embodiment import MOVE_FORWARD, STOP, TURN_LEFT
from crl_bench.harness.evaluate import OracleAgent, RandomAgent, evaluate, summarize
from crl_bench.registry import task_class, task_id, task_names

ALL = task_names()
GOAL_TASKS = task_names(goal=True)


def env_for(task: str) -> gym.Env:
    split = "pretrain" if task == "explore" else task_class(task).VAL_SPLIT
    return shared_env(task_id(task), split=split)


@pytest.mark.parametrize("task", ALL)
def test_api(task):
    env = env_for(task)
    obs, info = env.reset(seed=1)
    assert env.unwrapped.single_action_space == gym.spaces.Discrete(6)
    space = env.unwrapped.single_observation_space
    assert set(obs) == set(space.spaces)
    s = env.unwrapped.image_size
    assert obs["rgb"].shape == (1, s, s, 3) and obs["rgb"].dtype == torch.uint8
    assert obs["rgb"].float().std() > 1.0, "the frame is blank"
    for _ in range(3):
        obs, reward, term, trunc, info = env.step(MOVE_FORWARD)
    assert reward.shape == (1,) and term.shape == (1,) and trunc.shape == (1,)
    assert "endpoint_tiles" in info
    if task in GOAL_TASKS:
        for key in ("success", "spl", "softspl", "distance_to_goal"):
            assert key in info and info[key].shape == (1,)
            assert torch.isfinite(info[key]).all()


@pytest.mark.parametrize("task", ALL)
def test_same_seed_same_first_frame(task):
    env = env_for(task)
    a, _ = env.reset(seed=123)
    env.step(TURN_LEFT)
    b, _ = env.reset(seed=123)
    c, _ = env.reset(seed=124)
    assert torch.equal(a["rgb"], b["rgb"])
    for k in a:
        assert torch.equal(a[k], b[k])
    assert not torch.equal(a["rgb"], c["rgb"])


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_oracle_succeeds(task):
    env = env_for(task)
    records = evaluate(env, OracleAgent(env), range(12), progress=False)
    s = summarize(records)
    assert s["success"] >= 0.95, s
    assert s["spl"] >= 0.8, s


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_random_agent_fails(task):
    env = env_for(task)
    records = evaluate(env, RandomAgent(seed=0), range(12), progress=False)
    assert summarize(records)["success"] <= 0.1


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_stop_at_first_step_scores_zero(task):
    env = env_for(task)
    env.reset(options={"episode_index": 0})
    _, _, term, _, info = env.step(STOP)
    assert bool(term[0])
    assert float(info["softspl"][0]) == 0.0
    assert float(info["success"][0]) == 0.0


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_oracle_without_stop_is_not_success(task):
    env = env_for(task)
    base = env.unwrapped
    env.reset(options={"episode_index": 1})
    done, steps = False, 0
    while not done:
        a = int(base.oracle_action()[0])
        _, _, term, trunc, info = env.step(TURN_LEFT if a == STOP else a)
        done = bool(term[0] or trunc[0])
        steps += 1
    assert bool(trunc[0]) and not bool(term[0])
    assert float(info["distance_to_goal"][0]) < base.SUCCESS_DISTANCE  # it did get there...
    assert float(info["success"][0]) == 0.0  # ...but never called STOP
    assert float(info["spl"][0]) == 0.0


@pytest.mark.parametrize("task", ALL)
def test_forward_never_crosses_a_wall(task):
    env = env_for(task)
    base = env.unwrapped
    rng = np.random.default_rng(0)
    env.reset(seed=7)
    house = base.houses[0]  # after reset: a reset may load another house
    res = house.config.grid_resolution
    collisions = 0
    for _ in range(150):
        a = MOVE_FORWARD if rng.random() < 0.7 else TURN_LEFT
        before = base.agent_pos[0].numpy().copy()
        _, _, term, trunc, _ = env.step(a)
        after = base.agent_pos[0].numpy().copy()
        collisions += int(a == MOVE_FORWARD and np.array_equal(before, after))  # exact: a blocked move keeps it
        ts = np.linspace(0, 1, 50)[:, None]
        pts = before[None] + ts * (after - before)[None]
        cells = np.floor(pts[:, ::-1] / res).astype(int)
        assert house.wall_free[cells[:, 0], cells[:, 1]].all(), "moved through a wall"
        assert base.grids[0].is_navigable(after[None])[0]
        if bool(term[0] or trunc[0]):
            env.reset()
            house = base.houses[0]
    assert collisions > 0, "the walk never bumped into anything, so the test proves nothing"


def test_explore_counts_tiles():
    env = env_for("explore")
    env.reset(seed=3)
    info = None
    for _ in range(20):
        _, _, _, _, info = env.step(MOVE_FORWARD)
    base = env.unwrapped
    assert 1 <= int(info["endpoint_tiles"][0]) <= 21
    assert int(info["endpoint_tiles"][0]) == int(base.coverage.visited[0].sum())


def test_bad_input_errors():
    env = env_for("pointnav")
    env.reset(options={"episode_index": 0})
    with pytest.raises(ValueError, match="actions must be integers in"):
        env.step(7)
    with pytest.raises(ValueError, match="out of range"):
        env.reset(options={"episode_index": 10**6})
    with pytest.raises(ValueError, match="valid splits"):
        gym.make("CRL-PointNav-v0", split="nope")
    with pytest.raises(ValueError, match="valid: 'fixed', 'random'"):
        gym.make("CRL-PointNav-v0", episodes="sometimes")
    with pytest.raises(ValueError, match="physx_cuda"):
        gym.make("CRL-PointNav-v0", num_envs=4, sim_backend="physx_cpu")
    with pytest.raises(ValueError, match="valid tasks"):
        task_id("cooking")


def test_random_episodes_share_houses_and_respect_the_distance_range():
    env = shared_env("CRL-PointNav-v0", split="train", episodes="random", episodes_per_house=3,
                     distance_range=(1.0, 3.0), image_size=64)
    base = env.unwrapped
    env.reset(seed=5)
    houses = []
    for _ in range(6):
        env.reset()
        houses.append(base.loaded_houses[0])
        assert 1.0 - 0.05 <= float(base.start_distance[0]) <= 3.0 + 0.05
    # a new house only every 3 resets (the seeded reset counts as the first of its house)
    assert houses[0] == houses[1] and houses[2] == houses[3] == houses[4]
    with pytest.raises(ValueError, match="episodes_per_house"):
        gym.make("CRL-PointNav-v0", split="train", episodes="random", episodes_per_house=0)


def test_explore_coverage_reward_counts_new_tiles():
    env = shared_env("CRL-Explore-v0", split="val", episodes="fixed", max_episode_steps=50)
    env.reset(seed=0, options={"episode_index": 0})
    total, last = 0.0, None
    for a in [1] * 6 + [2, 2, 2, 2, 2, 2] + [1] * 6:
        _, r, _, _, info = env.step(a)
        total += float(r[0])
        if a == 2:
            assert float(r[0]) == 0.0  # turning in place visits no new tile
        last = info
    # float32 rewards of 0.1 x new tiles, summed in float64: one rounding a step at the total's scale
    tol = elementwise_atol(18, max(total, 1.0))
    assert total == pytest.approx(0.1 * (float(last["endpoint_tiles"][0]) - 1), abs=tol)
    assert total > 0


def test_min_steps_per_house_keeps_the_house():
    env = gym.make("CRL-PointNav-v0", split="train", episodes="random", episodes_per_house=1,
                   min_steps_per_house=5, image_size=32, max_episode_steps=10)
    try:
        env.reset(seed=0)
        house = env.unwrapped.loaded_houses[0]
        for _ in range(3):  # episodes ended by STOP after 1 step: too few steps to change house
            env.step(0)
            env.reset()
            assert env.unwrapped.loaded_houses[0] == house
        for _ in range(5):
            env.step(1)
        changed = False
        for _ in range(8):  # now each reset may draw a new house (random, so allow a repeat or two)
            env.reset()
            changed |= env.unwrapped.loaded_houses[0] != house
            for _ in range(5):
                env.step(1)
        assert changed
    finally:
        env.close()
    with pytest.raises(ValueError, match="min_steps_per_house"):
        gym.make("CRL-PointNav-v0", split="train", episodes="random", min_steps_per_house=-1)


def test_unmoved_camera_reuses_the_last_frame_exactly():
    env = gym.make("CRL-PointNav-v0", split="val", image_size=48, max_episode_steps=50)
    try:
        base = env.unwrapped
        obs, _ = env.reset(seed=0, options={"episode_index": 0})
        before = base.render_seconds
        obs2, *_ = env.step(STOP)  # STOP leaves the camera where it was: no new render
        assert base.render_seconds == before
        assert torch.equal(obs2["rgb"], obs["rgb"])
        base._render_cache = None  # a forced render of the same pose gives the same pixels
        assert torch.equal(base.render_rgb(), obs["rgb"])
        assert base.render_seconds > before
        obs3, _ = env.reset(seed=0, options={"episode_index": 1})
        obs4, *_ = env.step(TURN_LEFT)  # the camera turned: a new frame
        assert not torch.equal(obs4["rgb"], obs3["rgb"])
    finally:
        env.close()


@pytest.mark.parametrize("task", [t for t in GOAL_TASKS if task_class(t).REFERENCE_PATH == "grid"])
def test_random_episodes_load_the_full_field_when_the_agent_leaves_the_limited_one(task):
    # (InstructionNav's random episodes walk the oracle when drawn, which loads the full field.)
    # Random starts are drawn from a field searched only up to distance_range's end; the episode
    # starts on it and must switch to the full field, with exactly its values, once the agent
    # walks out of it.
    env = gym.make(task_id(task), split="train", episodes="random", distance_range=(1.0, 1.5),
                   image_size=32, max_episode_steps=200)
    try:
        base = env.unwrapped
        env.reset(seed=3)
        assert base._limited_fields == {0}
        grid, ep = base.grids[0], base.current_episodes[0]
        full = grid.distance_field(base.goal_cells(base.houses[0], grid, ep.goal))
        far = 0.0
        for _ in range(150):  # flee: forward where that leads away from the goal, else turn
            pos, head = base.agent_pos[0].numpy(), float(base.agent_heading[0])
            ahead = pos + base.agent_cfg.forward_step * np.array([np.cos(head), np.sin(head)])
            here, there = (full[tuple(grid.to_cell(p))] for p in (pos, ahead))
            flee = grid.is_navigable(ahead) and np.isfinite(there) and there > here
            _, _, term, trunc, info = env.step(MOVE_FORWARD if flee else TURN_LEFT)
            iy, ix = grid.to_cell(base.agent_pos[0].numpy())
            assert float(info["distance_to_goal"][0]) == float(full[iy, ix])
            far = max(far, float(full[iy, ix]))
            if far > 1.5:
                break
        assert far > 1.5 and not base._limited_fields  # it left the limited field: full field loaded
    finally:
        env.close()


def test_stop_keeps_the_pose_exactly():
    env = gym.make("CRL-PointNav-v0", split="val", image_size=32, max_episode_steps=50)
    try:
        base = env.unwrapped
        for k in range(6):
            env.reset(seed=0, options={"episode_index": k})
            pose = (base.agent_pos.clone(), base.agent_heading.clone(), base.agent_pitch.clone())
            count = base.render_count
            env.step(STOP)
            assert torch.equal(base.agent_pos, pose[0]) and torch.equal(base.agent_heading, pose[1])
            assert torch.equal(base.agent_pitch, pose[2]) and base.render_count == count
    finally:
        env.close()


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_dense_reward_is_habitat_shaping(task):
    """reward = decrease in geodesic distance + the task's slack (+ success reward on success)."""
    env = env_for(task)
    base = env.unwrapped
    env.reset(options={"episode_index": 2})
    prev = float(base.start_distance[0])
    for a in [MOVE_FORWARD, TURN_LEFT, MOVE_FORWARD, MOVE_FORWARD]:
        _, r, _, _, info = env.step(a)
        d = float(info["distance_to_goal"][0])
        # float32: two additions on distances of up to the start's (tests/tolerance.py)
        assert float(r[0]) == pytest.approx(prev - d + base.SLACK_REWARD, abs=elementwise_atol(2, max(prev, d, 1.0)))
        prev = d
    _, r, _, _, info = env.step(STOP)
    bonus = base.SUCCESS_REWARD * float(info["success"][0])
    assert float(r[0]) == pytest.approx(prev - float(info["distance_to_goal"][0]) + base.SLACK_REWARD + bonus,
                                        abs=elementwise_atol(3, max(prev, base.SUCCESS_REWARD)))


def test_slack_reward_per_task_and_override():
    assert task_class("pointnav").SLACK_REWARD == -0.01  # habitat's PointNav
    assert task_class("objectnav").SLACK_REWARD == task_class("imagenav").SLACK_REWARD == -1e-3
    env = gym.make("CRL-PointNav-v0", split="val", image_size=32, slack_reward=-0.5)
    try:
        env.reset(options={"episode_index": 0})
        _, r, _, _, info = env.step(TURN_LEFT)  # turning does not change the distance
        assert float(r[0]) == -0.5  # exact: the distance is unchanged, so 0 + (-0.5)
    finally:
        env.close()
    with pytest.raises(ValueError, match="slack_reward must be a finite number"):
        gym.make("CRL-PointNav-v0", split="val", slack_reward=float("nan"))


def test_evaluate_keeps_live_objects_out_of_collections_and_restores_gc():
    import gc

    class Probe(RandomAgent):
        frozen: list[int] = []

        def act(self, observations):
            self.frozen.append(gc.get_freeze_count())
            return super().act(observations)

    env = env_for("pointnav")
    assert gc.get_freeze_count() == 0
    evaluate(env, Probe(seed=0), range(2), progress=False)
    assert Probe.frozen and min(Probe.frozen) > 10_000  # frozen during the episodes
    assert gc.get_freeze_count() == 0  # and unfrozen after
