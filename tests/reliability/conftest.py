"""Shared by the reliability tests: two uninterrupted smoke sweeps with one seed, run side by side
once per session through the real CLI: the first is the reference every killed-and-resumed run and
every damaged copy is compared with, the second shows two uninterrupted runs are byte-identical."""

from __future__ import annotations

from pathlib import Path

import pytest

from reliability.faults import SMOKE_RUN, run_clis


@pytest.fixture(scope="session")
def smoke_runs(tmp_path_factory) -> tuple[Path, Path]:
    """``crl-bench run`` (crl, objectnav, smoke, 3 seeds) twice, uninterrupted and side by side:
    pretraining (``pretrain/crl-smoke``), three cells, the tables."""
    root = tmp_path_factory.mktemp("reference")
    outs = (root / "run", root / "again")
    run_clis([(SMOKE_RUN + ["--out", str(out)], root / f"{out.name}.log") for out in outs])
    return outs


@pytest.fixture(scope="session")
def smoke_reference(smoke_runs) -> Path:
    """The first uninterrupted sweep of :func:`smoke_runs`."""
    return smoke_runs[0]
