"""Probe cells of ``crl-bench run --task probe``: one encoder's probe results kept on disk, and the
probe table (:mod:`crl_bench.probes.report`) built from any such cells.

A cell is ``<out>/cells/<method>/probe/seed<k>/`` with ``k`` the encoder's *pretraining* seed
(``random-init`` rows: the initialisation seed). It holds ``cell.json`` (method, task ``probe``,
seed, source, architecture, input size, every task's metrics, the chance levels of the data, the
data directory) and ``predictions.npz`` (per task the test items' predictions, targets and houses,
so the table's house bootstrap can be redone from cells alone), plus ``nn_grid.png``. A cell whose
``cell.json`` exists is finished and skipped, as for downstream cells.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from crl_bench.checkpoint import atomic_write_bytes
from crl_bench.probes.linear import LinearProbeConfig
from crl_bench.probes.report import ProbeRow, bootstrap_gaps, markdown_table, results_record, write_report
from crl_bench.probes.run import check_input_size, probe_row, probe_settings
from crl_bench.probes.tasks import TaskResult, chance_levels

__all__ = ["PROBE_TASK", "cell_done", "load_row", "run_probe_cell", "write_probe_table"]

PROBE_TASK = "probe"
"""The task name of probe cells (``crl-bench run --task probe``)."""
CELL_FILE, ARRAYS_FILE = "cell.json", "predictions.npz"


def _save(cell_dir: Path, row: ProbeRow, in_size: int, extra: dict) -> dict:
    arrays = {}
    for task, res in row.results.items():
        arrays[f"{task}.pred"] = res.pred
        for name, a in (("target", res.target), ("groups", res.groups), ("columns", res.info.get("columns"))):
            if a is not None:
                arrays[f"{task}.{name}"] = np.asarray(a)
    cell_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(cell_dir / ARRAYS_FILE, **arrays)
    data = {"method": row.method, "task": PROBE_TASK, "seed": row.seed, "source": row.source,
            "architecture": row.architecture, "input_size": in_size, "timings": row.timings,
            "results": results_record(row), **extra}
    atomic_write_bytes(cell_dir / CELL_FILE, (json.dumps(data, indent=2, default=float) + "\n").encode())
    return data


def load_row(cell_dir: str | Path) -> ProbeRow:
    """The table row of a finished probe cell."""
    cell_dir = Path(cell_dir)
    data = json.loads((cell_dir / CELL_FILE).read_text())
    with np.load(cell_dir / ARRAYS_FILE, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    results = {}
    for task, r in data["results"].items():
        info = dict(r["info"])
        if f"{task}.columns" in arrays:
            info["columns"] = arrays[f"{task}.columns"]
        results[task] = TaskResult(r["metrics"], r["kind"], arrays[f"{task}.pred"], arrays.get(f"{task}.target"),
                                   info, arrays.get(f"{task}.groups"))
    return ProbeRow(data["method"], int(data["seed"]), data["source"], data["architecture"], results,
                    data.get("timings", {}))


def cell_done(cell_dir: str | Path) -> dict | None:
    """The ``cell.json`` of a finished probe cell, None when it has not finished."""
    path = Path(cell_dir) / CELL_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def run_probe_cell(cell_dir: str | Path, method: str, seed: int, source: str, get_encoder, get_data,
                   cfg: LinearProbeConfig | None = None) -> dict:
    """Probe one encoder into ``cell_dir`` unless that cell is finished; returns its ``cell.json``.

    Args:
        get_encoder: () -> the frozen encoder (called only when the cell runs).
        get_data: (input size) -> ``(data_dir, manifest, sets)`` of the probe data (idem).

    Raises:
        ProbeError: the encoder does not take the data's frame size.
    """
    cell_dir = Path(cell_dir)
    done = cell_done(cell_dir)
    if done is not None:
        return done
    encoder = get_encoder()
    data_dir, manifest, sets = get_data(int(encoder.in_size))
    check_input_size(encoder, f"{source} ({method})", manifest, data_dir)
    cfg = cfg or LinearProbeConfig()
    row = probe_row(method, seed, source, encoder, sets, cfg, grid=cell_dir / "nn_grid.png")
    return _save(cell_dir, row, int(encoder.in_size),
                 {"chance": chance_levels(sets), "data": {"dir": str(data_dir), "settings": manifest["settings"],
                                                          "code_version": manifest.get("code_version")},
                  "probe": probe_settings(cfg)})


def write_probe_table(cells: list[dict], out_dir: str | Path, n_boot: int = 1000, seed: int = 0) -> dict:
    """``probe_results.{md,csv,json}`` in ``out_dir`` from finished probe cells (``find_cells`` entries);
    returns ``{"markdown", "paths"}``."""
    rows = [load_row(c["_dir"]) for c in sorted(cells, key=lambda c: (c["method"], c["seed"]))]
    if not rows:
        raise ValueError("no finished probe cells")
    gaps = bootstrap_gaps(rows, n_boot=n_boot, seed=seed)
    chance = cells[0].get("chance")
    extra = {"cells": [c["_dir"] for c in cells], "data": cells[0].get("data"), "n_boot": n_boot}
    paths = write_report(out_dir, rows, gaps, chance, extra)
    return {"markdown": markdown_table(rows, gaps, chance), "paths": paths}
