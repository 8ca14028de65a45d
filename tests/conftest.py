"""Shared fixtures: real envs are expensive (seconds to create), so each is made once per session."""

from __future__ import annotations

import gymnasium as gym
import pytest

import crl_bench.tasks  # noqa: F401  (registers the tasks)

_ENVS: dict = {}


def shared_env(task_id: str, **kwargs) -> gym.Env:
    """A real env shared by every test that asks for the same (id, kwargs)."""
    key = (task_id, tuple(sorted(kwargs.items())))
    if key not in _ENVS:
        _ENVS[key] = gym.make(task_id, **kwargs)
    return _ENVS[key]


@pytest.fixture(scope="session", autouse=True)
def _close_envs():
    yield
    for env in _ENVS.values():
        env.close()
