"""A tiny probe data set rendered with real envs, built once per test session (helper of tests/probes)."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

from conftest import shared_env

from crl_bench.probes.data import ProbeDataConfig, build_probe_data

TINY = ProbeDataConfig(image_size=64, seed=0, val_houses=(0, 1, 2), test_houses=(0, 1), room_per_class=6,
                       free_per_bin=4, anchors=3, distractors=2)


def tiny_envs() -> dict:
    """The real envs (shared with the rest of the suite) the tiny data set renders with."""
    return {split: shared_env("CRL-Explore-v0", split=split, episodes="fixed", image_size=TINY.image_size)
            for split in ("val", "test")}


@lru_cache(maxsize=1)
def tiny_data() -> tuple[Path, dict]:
    """(directory, manifest) of the tiny probe data set (removed at exit)."""
    out = Path(tempfile.mkdtemp(prefix="crl_probe_data_"))
    atexit.register(shutil.rmtree, out, True)
    return out, build_probe_data(out, TINY, envs=tiny_envs())
