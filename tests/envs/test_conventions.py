"""ManiSkill's and Gymnasium's own habits, run against every registered task: gymnasium's
``check_env``, state save and restore, ``reset_to_env_states``, ``render_mode="rgb_array"`` and
ManiSkill's ``RecordEpisode`` (videos and trajectories, replayed exactly; the stock wrapper too); a reset to env states
starts a fresh episode, the end of an episode is final, ``render_mode="all"``, and an unsupported
``obs_mode`` is a ``NotImplementedError`` as in ManiSkill."""

from __future__ import annotations

import json

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

from crl_bench.embodiment import LOOK_UP, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from crl_bench.envs.wrappers import RecordEpisode, make_cpu_env
from crl_bench.registry import task_class, task_id, task_names

SIZE = 32
ACTIONS = [MOVE_FORWARD, TURN_LEFT, MOVE_FORWARD, LOOK_UP, TURN_RIGHT, MOVE_FORWARD, MOVE_FORWARD]


def _kwargs(task):
    return {"split": "pretrain" if task == "explore" else task_class(task).VAL_SPLIT, "image_size": SIZE}


@pytest.mark.parametrize("task", task_names())
def test_gymnasium_check_env(task):
    env = make_cpu_env(task, max_episode_steps=30, render_mode="rgb_array", **_kwargs(task))
    check_env(env)  # spaces, seeded determinism (np_random), step, render, re-make from env.spec
    env.reset(seed=5)
    assert np.array_equal(env.unwrapped.np_random.bit_generator.state["state"]["state"],
                          gym.utils.seeding.np_random(5)[0].bit_generator.state["state"]["state"])
    env.close()


def _run(env, actions):
    out = []
    for a in actions:
        obs, reward, term, trunc, info = env.step(a)
        out.append((obs["rgb"].clone(), float(reward[0]), {k: v.clone() for k, v in info.items()
                                                           if torch.is_tensor(v)}))
    return out


def _same(a, b):
    assert len(a) == len(b)
    for (ra, wa, ia), (rb, wb, ib) in zip(a, b):
        assert torch.equal(ra, rb) and wa == wb
        for k in ia:
            assert torch.equal(ia[k], ib[k]), k


@pytest.mark.parametrize("task", task_names())
def test_state_restores_the_next_steps(task):
    env = gym.make(task_id(task), **_kwargs(task))
    base = env.unwrapped
    env.reset(seed=3)
    _run(env, ACTIONS[:4])
    state, flat = base.get_state_dict(), base.get_state()
    first = _run(env, ACTIONS)
    base.set_state_dict(state)
    _same(first, _run(env, ACTIONS))
    base.set_state(flat)  # the flat vector restores the same
    _same(first, _run(env, ACTIONS))
    env.reset(seed=4)  # another episode, then back through reset_to_env_states: a fresh episode from that state
    _, info = env.reset(options={"reset_to_env_states": {"env_states": state}})
    after = base.get_state_dict()
    assert int(state["elapsed_steps"][0]) == 4 and int(after["elapsed_steps"][0]) == int(info["elapsed_steps"][0]) == 0
    for k, v in state.items():
        assert k == "elapsed_steps" or torch.equal(after[k], v), k
    _, _, _, _, info = env.step(MOVE_FORWARD)
    assert int(info["elapsed_steps"][0]) == 1  # ManiSkill's counter restarts, as after any reset
    with pytest.raises(ValueError, match="unknown state keys"):
        base.set_state_dict({"actors": {}})
    with pytest.raises(ValueError, match="state vector"):
        base.set_state(flat[:, :-1])
    env.close()


@pytest.mark.parametrize("task", ["pointnav", "explore"])
def test_the_end_of_an_episode_is_final(task):
    """After STOP ends an episode, further steps move nothing, count no step and earn nothing."""
    extra = {"stop_ends_episode": True} if task == "explore" else {}  # exploration's STOP is a no-op by default
    env = gym.make(task_id(task), max_episode_steps=50, **_kwargs(task), **extra)
    base = env.unwrapped
    env.reset(seed=2)
    env.step(MOVE_FORWARD)
    _, _, terminated, _, info = env.step(STOP)
    assert bool(terminated[0])
    ended, steps = base.get_state_dict(), int(info["elapsed_steps"][0])
    for a in (MOVE_FORWARD, TURN_LEFT, LOOK_UP, MOVE_FORWARD):
        _, reward, terminated, truncated, info = env.step(a)
        assert bool(terminated[0]) and not bool(truncated[0]) and float(reward[0]) == 0.0
        assert int(info["elapsed_steps"][0]) == steps
    now = base.get_state_dict()
    for k, v in ended.items():
        assert torch.equal(now[k], v), k
    env.reset(seed=2)
    _, _, terminated, _, info = env.step(MOVE_FORWARD)  # a reset starts the next one as usual
    assert not bool(terminated[0]) and int(info["elapsed_steps"][0]) == 1
    env.close()


def test_render_mode_all_shows_the_frame_and_the_sensor():
    env = gym.make("CRL-PointNav-v0", split="val", image_size=SIZE, render_mode="all")
    env.reset(seed=0)
    frame, sensor = env.unwrapped.render_rgb_array(), env.unwrapped.render_sensors()
    both = env.render()
    assert both.shape[:2] == frame.shape[:2] and both.shape[2] == frame.shape[2] + sensor.shape[2]
    assert torch.equal(both[:, :frame.shape[1], :frame.shape[2]].cpu(), frame.cpu())
    env.close()


def test_an_unsupported_obs_mode_is_also_a_not_implemented_error():
    with pytest.raises(NotImplementedError, match="obs_mode 'pointcloud' is not supported"):
        gym.make("CRL-PointNav-v0", split="val", obs_mode="pointcloud")


def test_render_rgb_array_draws_view_and_map():
    env = gym.make("CRL-ObjectNav-v0", split="val", image_size=SIZE, render_mode="rgb_array")
    env.reset(seed=0)
    a = env.render()
    assert a.shape[0] == 1 and a.shape[-1] == 3 and a.dtype == torch.uint8
    assert a.shape[2] > a.shape[1]  # the view beside the map
    for _ in range(4):
        env.step(env.unwrapped.oracle_action())
    assert not torch.equal(a, env.render())
    env.close()


def test_record_episode_video_and_exact_replay(tmp_path):
    env = gym.make("CRL-ObjectNav-v0", split="val", image_size=SIZE, render_mode="rgb_array", max_episode_steps=12)
    env = RecordEpisode(env, str(tmp_path), save_trajectory=True, save_video=True, max_steps_per_video=12)
    env.reset(seed=7, options={"episode_index": 0})
    for k in range(12):
        a = int(env.unwrapped.oracle_action()[0]) if k % 2 else env.action_space.sample()  # scalars too
        _, _, term, trunc, _ = env.step(a)
        if bool(term.any() or trunc.any()):
            break
    env.close()
    assert list(tmp_path.glob("*.mp4")) and (tmp_path / "0.mp4").stat().st_size > 0
    h5 = next(tmp_path.glob("*.h5"))
    meta = json.loads(h5.with_suffix(".json").read_text())
    assert meta["episodes"] and meta["env_info"]["env_id"] == "CRL-ObjectNav-v0"
    with h5py.File(h5) as f:
        traj = f["traj_0"]
        actions = np.asarray(traj["actions"]).reshape(-1)
        states = {k: np.asarray(v) for k, v in traj["env_states"].items()}
    replay = gym.make("CRL-ObjectNav-v0", split="val", image_size=SIZE, max_episode_steps=12)
    replay.reset(seed=7, options={"episode_index": 0})
    for t, a in enumerate(actions):
        replay.step(int(a))
        now = replay.unwrapped.get_state_dict()
        for k, v in states.items():
            assert np.array_equal(now[k].cpu().numpy().reshape(v[t + 1].shape), v[t + 1]), (t, k)
    replay.close()


def test_maniskills_stock_record_episode_records_our_envs(tmp_path):
    """ManiSkill's own wrapper, not the project's subclass, stepped with the env's sampled actions."""
    from mani_skill.utils.wrappers.record import RecordEpisode as StockRecordEpisode

    env = gym.make("CRL-PointNav-v0", split="val", image_size=SIZE, render_mode="rgb_array", max_episode_steps=6)
    env = StockRecordEpisode(env, str(tmp_path), save_trajectory=True, save_video=True, max_steps_per_video=6)
    env.action_space.seed(3)
    env.reset(seed=0)
    sampled = []
    for _ in range(6):
        a = env.action_space.sample()
        assert env.action_space.contains(a)
        sampled.append(int(a))
        _, _, term, trunc, _ = env.step(a)
        if bool(term.any() or trunc.any()):
            break
    env.close()
    assert (tmp_path / "0.mp4").stat().st_size > 0
    with h5py.File(next(tmp_path.glob("*.h5"))) as f:
        assert np.asarray(f["traj_0"]["actions"]).reshape(-1).tolist() == sampled


def test_record_episode_inside_maniskill_vector_env(tmp_path):
    env = gym.make("CRL-PointNav-v0", split="val", image_size=SIZE, render_mode="rgb_array", max_episode_steps=6)
    env = ManiSkillVectorEnv(RecordEpisode(env, str(tmp_path), save_trajectory=True, save_video=True,
                                           max_steps_per_video=6), auto_reset=False)
    env.reset(seed=0)
    for _ in range(6):
        env.step(torch.tensor([MOVE_FORWARD]))
    env.close()
    assert list(tmp_path.glob("*.mp4")) and list(tmp_path.glob("*.h5"))
