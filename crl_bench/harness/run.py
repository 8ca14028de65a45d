"""``crl-bench run``: encoders -> frozen downstream agents over seeds -> the paper's table.

For each method: get the encoder (``--encoder DIR``; else a finished pretraining run of the same
profile under ``<out>/pretrain/<method>-<profile>``; else pretrain one there, resuming if it was
interrupted); ``scratch`` trains its encoder end to end. For each task and seed: run the cell
(:func:`crl_bench.harness.downstream.run_cell`, skipped if finished). Then write the table.
"""

from __future__ import annotations

from pathlib import Path

from crl_bench.harness.downstream import DOWNSTREAM_TASKS, run_cell
from crl_bench.harness.tables import find_cells, markdown_table, write_tables
from crl_bench.methods import METHODS, method_class
from crl_bench.profiles import get_downstream_profile, get_profile
from crl_bench.rl import distributed

DOWNSTREAM_METHODS = tuple(METHODS) + ("scratch",)
"""Every pretraining method plus ``scratch``."""


def expand(names: list[str], valid: tuple[str, ...], what: str) -> list[str]:
    """``all`` -> every valid name; otherwise check each name (ValueError naming the valid ones)."""
    if names == ["all"] or names == "all":
        return list(valid)
    for n in names:
        if n not in valid:
            raise ValueError(f"unknown {what} {n!r}; valid {what}s: {', '.join(valid)} (or all)")
    return list(names)


def resolve_encoder(method: str, profile: str, out: Path, encoder: Path | None, weights: str | None,
                    progress: bool) -> Path | None:
    """The encoder checkpoint directory a method's downstream agents load (None for scratch)."""
    if method == "scratch":
        return None
    if encoder is not None:
        return Path(encoder)
    method_class(method)
    from crl_bench.pretrain import run_pretraining

    run_dir = out / "pretrain" / f"{method}-{profile}"
    if not (run_dir / "encoder" / "manifest.json").exists():
        run_pretraining(get_profile(profile, method=method), run_dir, resume=True, weights=weights,
                        progress=progress)
    return run_dir / "encoder"


def run(methods: list[str], tasks: list[str], profile: str = "small", seeds: int | None = None,
        encoder: Path | None = None, out: Path = Path("runs/run"), freeze: bool = True,
        weights: str | None = None, progress: bool = True, image_size: int | None = None) -> str:
    """Run the grid of (method, task, seed) cells, skipping finished ones; return the Markdown table."""
    methods = expand(methods, DOWNSTREAM_METHODS, "method")
    tasks = expand(tasks, DOWNSTREAM_TASKS, "task")
    out = Path(out)
    if encoder is not None and len(methods) != 1:
        raise ValueError("--encoder gives one encoder: run it with a single --method")
    for method in methods:
        enc_dir = resolve_encoder(method, profile, out, encoder, weights, progress)
        for task in tasks:
            overrides = {"method": method, "freeze_encoder": freeze}
            if image_size is not None:
                overrides["image_size"] = image_size
            cfg = get_downstream_profile(profile, task, **overrides)
            tag = method if freeze or method == "scratch" else f"{method}-nofreeze"
            for seed in range(seeds if seeds is not None else cfg.seeds):
                run_cell(cfg.replace(seed=seed), enc_dir, out / "cells" / tag / task / f"seed{seed}",
                         progress=progress)
    cells = [c for c in find_cells([out / "cells"])
             if c["method"] in methods and c["task"] in tasks]
    if distributed.context().is_main:
        write_tables(cells, out)
    return markdown_table(cells)
