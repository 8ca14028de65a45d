"""The task registry: built from the registered CRL- envs; a new task is one new class."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import pytest
from mani_skill.utils.registration import REGISTERED_ENVS, register_env

from crl_bench import registry
from crl_bench.harness.evaluate import metric_keys
from crl_bench.harness.run import run_tasks
from crl_bench.tasks.pointnav import PointNavEnv


def test_registry_lists_every_crl_env():
    ids = sorted(uid for uid in REGISTERED_ENVS if uid.startswith(registry.TASK_PREFIX))
    assert sorted(t.gym_id for t in registry.tasks().values()) == ids
    assert registry.task_names()[:3] == ("imagenav", "objectnav", "pointnav")  # the paper's table order
    for t in registry.tasks().values():
        assert registry.task_id(t.name) == t.gym_id and registry.task_class(t.gym_id) is t.cls
        assert (t.goal_key is not None) == t.has_goal
    with pytest.raises(ValueError, match="valid tasks"):
        registry.task_id("nope")


def test_a_new_task_is_one_class():
    @register_env("CRL-TestNav-v0", max_episode_steps=50)
    class TestNavEnv(PointNavEnv):
        TASK_NAME = "testnav"
        TABLE_ORDER = 50

    try:
        assert "testnav" in registry.task_names(goal=True) and "testnav" in run_tasks()
        assert metric_keys("testnav") == metric_keys("pointnav")
    finally:
        del REGISTERED_ENVS["CRL-TestNav-v0"]
        gym.registry.pop("CRL-TestNav-v0", None)
    assert "testnav" not in registry.task_names()


@pytest.mark.parametrize("module", ["crl_bench", "crl_bench.checkpoint", "crl_bench.harness.tables",
                                    "crl_bench.registry", "crl_bench.probes.report", "crl_bench.embodiment",
                                    "crl_bench.leaderboard.validate", "crl_bench.leaderboard.store"])
def test_light_modules_do_not_import_the_simulator(module):
    code = f"import sys, {module}; print(any(m in sys.modules for m in ('mani_skill', 'sapien')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
