"""The paper's Table 1 layout from any downstream cells, and SoftSPL training curves.

Rows are methods, column groups are tasks (SPL, SoftSPL, Success, DistanceToGoal; ``explore``:
coverage in tiles), each entry ``mean (standard error)`` over seeds, with the number of seeds stated.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from crl_bench.harness.downstream import aggregate  # noqa: E402
from crl_bench.harness.evaluate import COVERAGE_KEYS, METRIC_KEYS, metric_keys  # noqa: E402
from crl_bench.plots import save_figure  # noqa: E402

COLUMN_NAMES = {"spl": "SPL", "softspl": "SoftSPL", "success": "Success", "distance_to_goal": "DistanceToGoal",
                "tiles_visited": "Coverage"}
TASK_ORDER = ("imagenav", "objectnav", "pointnav", "explore")
CURVE_KEYS = {"explore": "episode_tiles_visited"}
"""Training-curve metric per task (default ``episode_softspl``)."""


def find_cells(run_dirs: list[Path]) -> list[dict]:
    """Every finished cell (``cell.json``) under the given directories."""
    cells = []
    for d in run_dirs:
        d = Path(d)
        if not d.exists():
            raise FileNotFoundError(f"{d} does not exist")
        for path in sorted(d.rglob("cell.json")):
            data = json.loads(path.read_text())
            if {"method", "task", "seed"} <= set(data):
                cells.append({**data, "_dir": str(path.parent)})
    return cells


def table_rows(cells: list[dict]) -> tuple[list[str], list[str], dict]:
    """(methods, tasks, {(method, task): aggregate}) of a set of cells."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for c in cells:
        groups.setdefault((c["method"], c["task"]), []).append(c)
    methods = sorted({m for m, _ in groups}, key=lambda m: (m == "scratch", m))
    tasks = [t for t in TASK_ORDER if any(t == tk for _, tk in groups)]
    tasks += sorted({tk for _, tk in groups} - set(tasks))
    return methods, tasks, {k: aggregate(v) for k, v in groups.items()}


def _fmt(agg: dict | None, metric: str) -> str:
    if agg is None or metric not in agg:
        return "-"
    m = agg[metric]
    se = "" if m["se"] != m["se"] else f" ({m['se']:.3f})"
    return f"{m['mean']:.3f}{se}"


def _n_seeds(agg: dict) -> int:
    return next(iter(agg.values()))["n"]


def markdown_table(cells: list[dict]) -> str:
    """Table 1 as Markdown."""
    methods, tasks, aggs = table_rows(cells)
    header = ["method"] + [f"{t} {COLUMN_NAMES[m]}" for t in tasks for m in metric_keys(t)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for method in methods:
        row = [method] + [_fmt(aggs.get((method, t)), m) for t in tasks for m in metric_keys(t)]
        lines.append("| " + " | ".join(row) + " |")
    seeds = sorted({_n_seeds(aggs[k]) for k in aggs})
    lines.append("")
    lines.append(f"Mean (standard error) over {', '.join(map(str, seeds))} seed(s) per cell; "
                 "DistanceToGoal in metres (lower is better)"
                 + ("; Coverage in distinct 0.1 m tiles visited per episode." if "explore" in tasks else "."))
    return "\n".join(lines)


def csv_table(cells: list[dict]) -> str:
    """Table 1 as CSV: one row per (method, task) with mean, se and n of each metric."""
    methods, tasks, aggs = table_rows(cells)
    buf = io.StringIO()
    w = csv.writer(buf)
    keys = METRIC_KEYS + COVERAGE_KEYS
    w.writerow(["method", "task", "n_seeds"] + [f"{m}_{s}" for m in keys for s in ("mean", "se")])
    for method in methods:
        for task in tasks:
            agg = aggs.get((method, task))
            if agg is None:
                continue
            w.writerow([method, task, _n_seeds(agg)] + [f"{agg[m][s]:.6f}" if m in agg else ""
                                                         for m in keys for s in ("mean", "se")])
    return buf.getvalue()


def plot_curves(cells: list[dict], out: Path, key: str = "episode_softspl") -> Path:
    """SoftSPL over training frames (``explore``: tiles visited), one panel per task, one line per
    method (mean over seeds)."""
    by_task: dict[str, dict[str, list[tuple[np.ndarray, np.ndarray]]]] = {}
    default_key = key
    for c in cells:
        path = Path(c["_dir"]) / "metrics.csv"
        if not path.exists():
            continue
        key = CURVE_KEYS.get(c["task"], default_key)
        rows = [r for r in csv.DictReader(open(path)) if r.get(key, "") not in ("", None)]
        if rows:
            xs = np.array([float(r["frames"]) for r in rows])
            ys = np.array([float(r[key]) for r in rows])
            by_task.setdefault(c["task"], {}).setdefault(c["method"], []).append((xs, ys))
    tasks = sorted(by_task) or ["(no curves)"]
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 3.6), dpi=110, squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for method, series in sorted(by_task.get(task, {}).items()):
            grid = np.linspace(0, min(s[0].max() for s in series), 50)
            ys = np.mean([np.interp(grid, x, y) for x, y in series], axis=0)
            ax.plot(grid, ys, label=f"{method} (n={len(series)})", lw=1.3)
        name = CURVE_KEYS.get(task, default_key).replace("episode_", "")
        ax.set_title(f"{task}: {name} of training episodes", fontsize=9)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, out)


def write_tables(cells: list[dict], out_dir: Path) -> dict[str, Path]:
    """results.md, results.csv, results.json and training_curves.png in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    methods, tasks, aggs = table_rows(cells)
    paths = {"md": out_dir / "results.md", "csv": out_dir / "results.csv", "json": out_dir / "results.json",
             "png": out_dir / "training_curves.png"}
    paths["md"].write_text(markdown_table(cells) + "\n")
    paths["csv"].write_text(csv_table(cells))
    paths["json"].write_text(json.dumps({f"{m}/{t}": aggs[(m, t)] for m in methods for t in tasks
                                         if (m, t) in aggs}, indent=2))
    plot_curves(cells, paths["png"])
    return paths
