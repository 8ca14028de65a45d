"""The pipelined render (crl_bench.envs.camera): the picture submitted when the camera moves and
collected by the observation is the picture of the camera's current pose, the same as a render
taken at that moment, and a step that does not move the camera renders nothing new."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

import crl_bench.tasks  # noqa: F401


def test_the_pipelined_picture_is_the_current_views_picture():
    env = gym.make("CRL-ObjectNav-v0", split="val", num_envs=1, image_size=32)
    u = env.unwrapped
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    collected = 0
    for _ in range(40):
        count = u.render_count
        obs, *_ = env.step(int(rng.integers(1, 6)))
        moved = u.render_count > count
        collected += moved
        u._render_cache = None  # render the same pose afresh, the unpipelined way
        fresh = u._get_obs_sensor_data()["rgb"]["rgb"]
        assert torch.equal(obs["rgb"], fresh)
    assert collected > 20  # most steps moved the camera and collected a submitted picture
    env.close()
