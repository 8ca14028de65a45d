"""Optional wandb logging (``pip install 'crl-bench[wandb]'``): offline by default, no account.

A run's wandb id is derived from its run directory, so ``--resume`` continues the same wandb run
instead of starting a new one; the package is checked when a config asks for it (before any
training), and the run is finished when training ends.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path


def check_wandb() -> None:
    """ValueError naming the fix when the wandb package is missing."""
    if importlib.util.find_spec("wandb") is None:
        raise ValueError("wandb=True needs the wandb package: pip install 'crl-bench[wandb]' (or pip install wandb)")


def run_id(run_dir) -> str:
    """The wandb run id of a run directory (stable across resumes of the same directory)."""
    return hashlib.sha1(str(Path(run_dir).resolve()).encode()).hexdigest()[:16]


def init_run(run_dir, config: dict, name: str | None = None):
    """Start (or resume) the wandb run of ``run_dir``, offline unless ``WANDB_MODE`` says otherwise."""
    check_wandb()
    import wandb

    os.environ.setdefault("WANDB_MODE", "offline")
    os.environ.setdefault("WANDB_SILENT", "true")
    return wandb.init(project="crl-bench", id=run_id(run_dir), resume="allow", dir=str(run_dir), config=config,
                      name=name or Path(run_dir).name)
