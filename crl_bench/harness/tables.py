"""The paper's Table 1 layout from any downstream cells, and SoftSPL training curves.

Rows are methods, column groups are tasks (SPL, SoftSPL, Success, DistanceToGoal; ``explore``:
coverage in tiles), each entry ``mean (standard error)`` over seeds, with the number of seeds stated.

A second table gives each method's gap to a reference row per task (``scratch`` when it has cells
of the task, else the table's first method) with a 95% bootstrap interval
(:func:`bootstrap_gaps`): each replicate resamples the seeds of both rows and the evaluation
episodes by test house (``episodes.jsonl`` of every cell; the same houses for both rows). A cell
without ``episodes.jsonl`` counts only through its seed.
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

from crl_bench.bootstrap import cluster_counts, cluster_means, interval, mean_se, seed_means  # noqa: E402
from crl_bench.figures import save_figure  # noqa: E402
from crl_bench.files import load_json, load_jsonl  # noqa: E402
from crl_bench.harness.evaluate import metric_keys, redo_fix  # noqa: E402
from crl_bench.metrics import COVERAGE_METRICS, GOAL_METRICS  # noqa: E402
from crl_bench.probes.cells import PROBE_TASK  # noqa: E402

COLUMN_NAMES = {"spl": "SPL", "softspl": "SoftSPL", "success": "Success", "distance_to_goal": "DistanceToGoal",
                "endpoint_tiles": "Tiles", "swept_cells_1m": "Swept1m", "swept_cells_0p5m": "Swept0.5m",
                "swept_share_1m": "Swept1mShare", "seen_area": "SeenArea", "seen_share": "SeenShare",
                "rooms_entered": "Rooms", "rooms_share": "RoomsShare", "categories_seen": "Categories"}
REFERENCE = "scratch"
"""The preferred reference row of the gap table (random-init does not exist downstream)."""


def curve_key(task: str, default_key: str) -> str:
    """Training-curve metric of a task: ``default_key`` for a goal task, the episode's first metric
    (coverage) for a task without a goal. Reads the task registry (imports the envs on first use)."""
    from crl_bench.registry import tasks

    info = tasks().get(task)
    return f"episode_{info.metrics[0]}" if info is not None and not info.has_goal else default_key


def aggregate(cells: list[dict],
              keys: tuple[str, ...] = GOAL_METRICS + COVERAGE_METRICS) -> dict[str, dict[str, float]]:
    """Mean and standard error over seeds of each metric of ``keys`` the cells all report:
    ``{metric: {mean, se, n}}``."""
    out = {}
    for m in keys:
        if not cells or any(m not in c for c in cells):
            continue
        out[m] = mean_se([c[m] for c in cells])
    return out


def find_cells(run_dirs: list[Path], probe: bool = False, il: bool = False) -> list[dict]:
    """Every finished downstream RL cell (``cell.json``) under the given directories; ``probe``: the
    probe cells (task ``probe``, :mod:`crl_bench.probes.cells`) instead; ``il``: the imitation cells
    (those with a ``learner``, :mod:`crl_bench.harness.imitation`) instead."""
    cells = []
    for d in run_dirs:
        d = Path(d)
        if not d.exists():
            raise FileNotFoundError(f"{d} does not exist")
        for path in sorted(d.rglob("cell.json")):
            data = load_json(path, redo_fix(path.parent))
            if ({"method", "task", "seed"} <= set(data) and (data["task"] == PROBE_TASK) == probe
                    and ("learner" in data) == il):
                cells.append({**data, "_dir": str(path.parent)})
    return cells


def table_rows(cells: list[dict]) -> tuple[list[str], list[str], dict]:
    """(methods, tasks, {(method, task): aggregate}) of a set of cells."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for c in cells:
        groups.setdefault((c["method"], c["task"]), []).append(c)
    methods = sorted({m for m, _ in groups}, key=lambda m: (m == "scratch", m))
    from crl_bench.registry import task_names  # table order (imports the envs on first use)

    tasks = [t for t in task_names() if any(t == tk for _, tk in groups)]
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


def house_of(episode_id: str) -> str:
    """The house of a fixed episode from its id (``<task>-<split>-<house>-<k>``; else the id itself)."""
    parts = str(episode_id).rsplit("-", 2)
    return parts[1] if len(parts) == 3 else str(episode_id)


def _read_episodes(cell: dict) -> list[dict] | None:
    path = Path(cell["_dir"]) / "episodes.jsonl"
    if not path.is_file():
        return None
    return load_jsonl(path, redo_fix(path.parent), required=("episode_id",))


def reference_of(methods: list[str], task: str, aggs: dict) -> str:
    """The reference row of a task: ``scratch`` when it has cells there, else the first method that has."""
    have = [m for m in methods if (m, task) in aggs]
    return REFERENCE if REFERENCE in have else have[0]


def _cell_replicates(cell: dict, records: list[dict] | None, metric: str, houses: dict[str, int],
                     counts: np.ndarray) -> np.ndarray:
    """(n_boot,) the cell's mean of ``metric`` over the episodes of each replicate's drawn houses."""
    if not records or any(r.get(metric) is None for r in records):
        return np.full(len(counts), float(cell[metric]))
    h = np.array([houses[house_of(r["episode_id"])] for r in records])
    return cluster_means(h, [float(r[metric]) for r in records], counts)


def bootstrap_gaps(cells: list[dict], n_boot: int = 1000, seed: int = 0) -> dict[tuple[str, str], dict]:
    """``{(method, task): {metric: {"gap", "lo", "hi", "reference", "n_boot", "houses"}}}``: each
    method's gap (mean over its seeds minus the reference row's) with a 95% interval (module doc)."""
    methods, tasks, aggs = table_rows(cells)
    rng = np.random.default_rng(seed)
    out: dict = {}
    for task in tasks:
        ref = reference_of(methods, task, aggs)
        mine = [c for c in cells if c["task"] == task]
        records = {c["_dir"]: _read_episodes(c) for c in mine}
        labels = sorted({house_of(r["episode_id"]) for recs in records.values() for r in recs or ()})
        houses = {h: k for k, h in enumerate(labels)}
        counts = cluster_counts(max(len(labels), 1), n_boot, rng)  # shared by every row: paired on houses
        for metric in metric_keys(task):
            reps = {m: [_cell_replicates(c, records[c["_dir"]], metric, houses, counts)
                        for c in sorted(mine, key=lambda c: c["seed"]) if c["method"] == m and metric in c]
                    for m in methods if (m, task) in aggs}
            if not reps.get(ref):
                continue
            for m in methods:
                if m == ref or not reps.get(m):
                    continue
                boot = seed_means(reps[m], rng) - seed_means(reps[ref], rng)
                lo, hi = interval(boot)
                gap = aggs[(m, task)][metric]["mean"] - aggs[(ref, task)][metric]["mean"]
                out.setdefault((m, task), {})[metric] = {"gap": float(gap), "lo": lo, "hi": hi, "reference": ref,
                                                         "n_boot": n_boot, "houses": len(labels)}
    return out


def gap_table(cells: list[dict], gaps: dict) -> str:
    """The gap table (Markdown) and its note; empty when no method has a reference to differ from."""
    if not gaps:
        return ""
    methods, tasks, aggs = table_rows(cells)
    cols = [(t, m) for t in tasks for m in metric_keys(t)]
    header = ["gap to reference (95% CI)"] + [f"{t} {COLUMN_NAMES[m]}" for t, m in cols]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    refs = {t: reference_of(methods, t, aggs) for t in tasks}
    for method in methods:
        row = [method]
        for t, m in cols:
            g = gaps.get((method, t), {}).get(m)
            row.append("reference" if refs[t] == method else
                       "-" if g is None else f"{g['gap']:+.3f} [{g['lo']:+.3f}, {g['hi']:+.3f}]")
        lines.append("| " + " | ".join(row) + " |")
    n_boot = next(iter(next(iter(gaps.values())).values()))["n_boot"]
    lines += ["", "Gap of each row's mean to the reference row ("
              + ", ".join(f"{t}: {r}" for t, r in refs.items()) + f"); 95% intervals from {n_boot} bootstrap "
              "replicates, each resampling the seeds of both rows and the evaluation episodes by test house "
              "(the same houses for both rows)."]
    return "\n".join(lines)


def markdown_table(cells: list[dict], gaps: dict | None = None) -> str:
    """Table 1 as Markdown, then the gap table (``gaps``: :func:`bootstrap_gaps`, computed when None)."""
    methods, tasks, aggs = table_rows(cells)
    header = ["method"] + [f"{t} {COLUMN_NAMES[m]}" for t in tasks for m in metric_keys(t)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for method in methods:
        row = [method] + [_fmt(aggs.get((method, t)), m) for t in tasks for m in metric_keys(t)]
        lines.append("| " + " | ".join(row) + " |")
    seeds = sorted({_n_seeds(aggs[k]) for k in aggs})
    lines.append("")
    coverage = any("endpoint_tiles" in metric_keys(t) for t in tasks)
    lines.append(f"Mean (standard error) over {', '.join(map(str, seeds))} seed(s) per cell; "
                 "DistanceToGoal in metres (lower is better)"
                 + ("; coverage per episode: Tiles, the CRL authors' distinct 0.1 m end-point tiles; Swept, "
                    "floor cells the path crossed; SeenArea (m²) and SeenShare, navigable floor in view within "
                    "3.2 m (crl_bench/envs/coverage.py)." if coverage else "."))
    extra = gap_table(cells, bootstrap_gaps(cells) if gaps is None else gaps)
    return "\n".join(lines + (["", extra] if extra else []))


def csv_table(cells: list[dict], gaps: dict | None = None) -> str:
    """Table 1 as CSV: one row per (method, task) with mean, se and n of each metric, then the
    reference row and, per metric, the gap to it and its 95% interval (empty for the reference)."""
    methods, tasks, aggs = table_rows(cells)
    gaps = bootstrap_gaps(cells) if gaps is None else gaps
    buf = io.StringIO()
    w = csv.writer(buf)
    keys = GOAL_METRICS + COVERAGE_METRICS
    w.writerow(["method", "task", "n_seeds"] + [f"{m}_{s}" for m in keys for s in ("mean", "se")]
               + ["gap_reference"] + [f"{m}_gap{s}" for m in keys for s in ("", "_lo", "_hi")])
    for method in methods:
        for task in tasks:
            agg = aggs.get((method, task))
            if agg is None:
                continue
            g = gaps.get((method, task), {})
            w.writerow([method, task, _n_seeds(agg)] + [f"{agg[m][s]:.6f}" if m in agg else ""
                                                         for m in keys for s in ("mean", "se")]
                       + [reference_of(methods, task, aggs)]
                       + [f"{g[m][s]:.6f}" if m in g else "" for m in keys for s in ("gap", "lo", "hi")])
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
        key = curve_key(c["task"], default_key)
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
        name = curve_key(task, default_key).replace("episode_", "")
        ax.set_title(f"{task}: {name} of training episodes", fontsize=9)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
        if by_task.get(task):
            ax.legend(fontsize=7)
    return save_figure(fig, out)


def write_tables(cells: list[dict], out_dir: Path, n_boot: int = 1000) -> dict[str, Path]:
    """results.md, results.csv, results.json and training_curves.png in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    methods, tasks, aggs = table_rows(cells)
    paths = {"md": out_dir / "results.md", "csv": out_dir / "results.csv", "json": out_dir / "results.json",
             "png": out_dir / "training_curves.png"}
    gaps = bootstrap_gaps(cells, n_boot=n_boot)
    paths["md"].write_text(markdown_table(cells, gaps) + "\n")
    paths["csv"].write_text(csv_table(cells, gaps))

    def with_gaps(m: str, t: str) -> dict:  # each metric's entry also holds its gap to the reference
        g = gaps.get((m, t), {})
        return {k: {**v, **({"gap_reference": g[k]["reference"], "gap": g[k]["gap"], "gap_lo": g[k]["lo"],
                             "gap_hi": g[k]["hi"]} if k in g else {})} for k, v in aggs[(m, t)].items()}

    paths["json"].write_text(json.dumps({f"{m}/{t}": with_gaps(m, t) for m in methods for t in tasks
                                         if (m, t) in aggs}, indent=2))
    plot_curves(cells, paths["png"])
    return paths
