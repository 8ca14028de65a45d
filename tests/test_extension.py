"""A new task, a new method and a new probe are each written in one file of a user's own (here, one
module made for the test) and seen by the registry, the CLI, the harness and the tables."""

from __future__ import annotations

import importlib
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import pytest
from mani_skill.utils.registration import REGISTERED_ENVS

from crl_bench import registry
from crl_bench.cli import main

EXTENSION = '''
import numpy as np
from mani_skill.utils.registration import register_env

from crl_bench.methods.base import register_method
from crl_bench.methods.crl import RandomExploration
from crl_bench.probes.tasks import ProbeTask, TaskResult, register_probe
from crl_bench.tasks.explore import ExploreEnv


@register_env("CRL-ShortExplore-v0", max_episode_steps=50)
class ShortExploreEnv(ExploreEnv):
    """Exploration in 50-step episodes."""

    TASK_NAME = "shortexplore"
    TABLE_ORDER = 60


@register_method
class Ambler(RandomExploration):
    """The random walker under another name."""

    name = "ambler"


def same_house(feats, sets, cfg):
    """Is a test frame's nearest neighbour (cosine) a frame of the same house?"""
    room = sets["room"]
    test = np.nonzero(room["part"] == 2)[0]
    f = feats["room"][test] / np.linalg.norm(feats["room"][test], axis=1, keepdims=True).clip(1e-12)
    sim = f @ f.T
    np.fill_diagonal(sim, -np.inf)
    houses = room["house"][test]
    hits = houses[sim.argmax(axis=1)] == houses
    return TaskResult({"recall_at_1": float(hits.mean())}, "hits", hits, groups=houses)


register_probe(ProbeTask("same_house", "recall_at_1", (("recall_at_1", "same house R@1"),), same_house))
'''


@pytest.fixture
def extension(tmp_path, monkeypatch):
    """The user's module, imported; everything it registered is removed afterwards."""
    from crl_bench.methods import METHODS
    from crl_bench.probes.tasks import PRIMARY, PROBES

    (tmp_path / "my_extension.py").write_text(textwrap.dedent(EXTENSION))
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        yield importlib.import_module("my_extension")
    finally:
        sys.modules.pop("my_extension", None)
        REGISTERED_ENVS.pop("CRL-ShortExplore-v0", None)
        gym.registry.pop("CRL-ShortExplore-v0", None)
        METHODS.pop("ambler", None)
        PROBES.pop("same_house", None)
        PRIMARY.pop("same_house", None)


def test_a_task_a_method_and_a_probe_each_from_one_file(extension, tmp_path, capsys, monkeypatch):
    from crl_bench.harness.run import downstream_methods, run_tasks
    from crl_bench.harness.tables import find_cells, markdown_table

    assert "shortexplore" in registry.task_names(goal=False) and "shortexplore" in run_tasks()
    assert "ambler" in downstream_methods()
    # the CLI pretrains the new method on the new task, two env processes (the workers import the
    # task's module), and exports its encoder
    out = tmp_path / "run"
    assert main(["pretrain", "--profile", "smoke", "--method", "ambler", "--task", "shortexplore",
                 "--num-envs", "2", "--out", str(out)]) == 0
    assert (out / "encoder" / "manifest.json").is_file()
    assert '"task": "shortexplore"' in (out / "config.json").read_text()
    # the probe table has the new probe's column (the tiny probe data of tests/probes)
    monkeypatch.syspath_prepend(str(Path(__file__).parent / "probes"))
    from tiny import tiny_data

    data_dir, _ = tiny_data()
    assert main(["probe", "--encoders", str(out), "--data-dir", str(data_dir), "--out", str(tmp_path / "probe"),
                 "--random-init-seeds", "1", "--bootstrap", "20"]) == 0
    table = (tmp_path / "probe" / "probe_results.md").read_text()
    assert "same house R@1" in table and "| ambler | 1 |" in table
    # the harness's tables find cells of the new method on the new task
    cell = tmp_path / "cells" / "ambler" / "shortexplore" / "seed0"
    cell.mkdir(parents=True)
    (cell / "cell.json").write_text('{"method": "ambler", "task": "shortexplore", "seed": 0, "endpoint_tiles": 3.0}')
    assert "shortexplore" in markdown_table(find_cells([tmp_path / "cells"]))
    capsys.readouterr()
