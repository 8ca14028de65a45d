"""Imitation cells through the harness share the cache of the oracle's walks: a second BC cell of
another seed renders only the episodes not yet cached (none again), DAgger's iteration 0 reuses
BC's walks, and ``crl-bench run`` keeps the cache in ``<out>/il_walks`` by default."""

import json

from crl_bench.harness.imitation import cell_dir_of, run_il_cell
from crl_bench.il import walks as W
from crl_bench.il.trainer import _draw
from crl_bench.profiles import get_il_profile

TASK = "objectnav"  # one evaluation split and no shuffled control: the cheapest cells


def _draw_of(cfg):
    import numpy as np

    from crl_bench.envs.episodes import load_episodes

    return set(_draw(list(range(len(load_episodes(TASK, "train")))), cfg.episodes_per_iteration,
                     np.random.default_rng([cfg.seed, 0])))


def test_bc_cells_share_the_walk_cache(tmp_path):
    walks_dir = tmp_path / "il_walks"
    cfg0 = get_il_profile("smoke", TASK, "bc", eval_episodes=1)
    counts = [W.RENDERED["episodes"]]

    def cell(cfg, learner="bc"):
        run_il_cell(cfg, "random-init", None, cell_dir_of(tmp_path, "random-init", TASK, learner, cfg.seed),
                    "small_cnn", progress=False, walks_dir=walks_dir)
        counts.append(W.RENDERED["episodes"])

    cell(cfg0)
    first = _draw_of(cfg0)
    files = {p: p.stat().st_mtime_ns for p in walks_dir.rglob("ep*.safetensors")}
    assert counts[1] - counts[0] == len(first) == len(files)
    cfg1 = cfg0.replace(seed=1)
    cell(cfg1)
    assert counts[2] - counts[1] == len(_draw_of(cfg1) - first)  # only the walks not cached yet
    assert all(p.stat().st_mtime_ns == t for p, t in files.items())  # the cached ones untouched
    cell(get_il_profile("smoke", TASK, "dagger", eval_episodes=1, iterations=1), "dagger")
    assert counts[3] == counts[2]  # DAgger's iteration 0 (beta = 1) is BC's walks
    data = json.loads((cell_dir_of(tmp_path, "random-init", TASK, "bc", 1) / "cell.json").read_text())
    assert data["train_s"] is not None and "test" in data["splits"]
    assert len(list(walks_dir.glob(f"{TASK}-train-*"))) == 1
    # a finished cell asked for with another config is a named error, not silently reused
    import pytest

    with pytest.raises(ValueError, match=r"another config \(lr differ\).*delete the cell directory"):
        run_il_cell(cfg1.replace(lr=1e-3), "random-init", None, cell_dir_of(tmp_path, "random-init", TASK, "bc", 1),
                    "small_cnn", progress=False, walks_dir=walks_dir)
