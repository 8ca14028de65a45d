"""CRL-Explore-v0's pretraining options and the diagnostics every task reports, on real
rendered envs: STOP ends an episode only when asked, blocked moves and the pitch limit show in the
info, and pretraining keeps a house for ``min_steps_per_house`` steps."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

from crl_bench.embodiment import LOOK_DOWN, MOVE_FORWARD, STOP
from crl_bench.envs.vector import make_vector_env


@pytest.mark.parametrize("stop_ends", [False, True])
def test_stop_ends_the_episode_only_when_asked(stop_ends):
    env = gym.make("CRL-Explore-v0", split="pretrain", image_size=32, stop_ends_episode=stop_ends)
    try:
        env.reset(seed=0)
        _, _, term, _, info = env.step(STOP)
        assert bool(term[0]) == stop_ends
        assert ("fail" in info) == stop_ends
        if not stop_ends:  # a no-op: the agent still moves afterwards
            pos = env.unwrapped.agent_pos.clone()
            for _ in range(4):
                env.step(MOVE_FORWARD)
                env.step(2)
            assert not torch.equal(pos, env.unwrapped.agent_pos)
    finally:
        env.close()


def test_blocked_and_pitch_limit_are_reported():
    env = gym.make("CRL-Explore-v0", split="pretrain", image_size=32)
    try:
        env.reset(seed=1)
        base = env.unwrapped
        blocked = False
        for _ in range(80):  # straight ahead until a wall stops the agent
            _, _, _, _, info = env.step(MOVE_FORWARD)
            if bool(info["blocked"][0]):
                blocked = True
                break
        assert blocked and float(base.last_collision.float().sum()) == 1
        _, _, _, _, info = env.step(2)  # a turn is never blocked
        assert not bool(info["blocked"][0])
        limits = []
        for _ in range(4):  # 10 degrees a step, clipped at 30
            _, _, _, _, info = env.step(LOOK_DOWN)
            limits.append(bool(info["pitch_at_limit"][0]))
        assert limits == [False, False, True, True]
    finally:
        env.close()


def test_pretraining_keeps_a_house_for_min_steps_per_house():
    kwargs = dict(max_episode_steps=6, image_size=32, stop_ends_episode=True)
    for steps, expect_same in ((30, True), (0, False)):
        envs = make_vector_env("explore", 1, seed=0, backend="cpu", split="pretrain",
                               min_steps_per_house=steps, **kwargs)
        try:
            envs.reset(seed=0)
            houses = set()
            for _ in range(4 * 6):  # four episodes of 6 steps
                envs.step(torch.tensor([MOVE_FORWARD]))
                houses.add(int(envs.call("loaded_houses")[0]))
            assert (len(houses) == 1) == expect_same, houses
        finally:
            envs.close()
