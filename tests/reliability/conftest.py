"""Shared by the reliability tests: one uninterrupted smoke sweep, run once per session through the
real CLI, the reference every killed-and-resumed run and every damaged copy is compared with."""

from __future__ import annotations

from pathlib import Path

import pytest
from faults import SMOKE_RUN, run_cli


@pytest.fixture(scope="session")
def smoke_reference(tmp_path_factory) -> Path:
    """``crl-bench run`` (crl, objectnav, smoke, 3 seeds) run once, uninterrupted: pretraining
    (``pretrain/crl-smoke``), three cells, the tables."""
    root = tmp_path_factory.mktemp("reference")
    out = root / "run"
    run_cli(SMOKE_RUN + ["--out", str(out)], root / "run.log")
    return out
