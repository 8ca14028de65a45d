"""Probe tables: one row per method (mean (standard error) over pretraining seeds), a random-init
floor, and a 95% bootstrap confidence interval of each method's gap to it.

The bootstrap (:mod:`crl_bench.bootstrap`) resamples, per replicate, the test *houses* (each
bringing all its frames or queries; the same resample for every row, so the gap is paired on
houses) and, independently, the pretraining seeds of the method and the initialisation seeds of
the random-init row; the gap is the difference of the seed-means of the task's primary metric
(:data:`crl_bench.probes.tasks.PRIMARY`) on the resampled items. Frames of one house are
correlated, so resampling frames as if independent (``unit="item"``) gives intervals that are too
narrow; photos of an image folder have no house and are resampled one by one. A gap whose
interval holds 0 is no difference.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crl_bench.bootstrap import cluster_members, draw, interval, mean_se, resample_items
from crl_bench.probes.tasks import IMAGES_COLUMNS, PRIMARY, PROBES, TaskResult

__all__ = ["FLOOR", "ProbeRow", "aggregate", "bootstrap_gaps", "csv_table", "markdown_table", "results_record",
           "write_report"]

FLOOR = "random-init"
"""Method name of the frozen randomly initialised encoder rows."""


def task_order() -> tuple[str, ...]:
    """The tasks in table order: the registered probe tasks, then a user's image folder."""
    return (*PROBES, "images")


def columns(task: str) -> tuple[tuple[str, str], ...]:
    """``(metric, header)`` of a task's report columns."""
    return IMAGES_COLUMNS if task == "images" else PROBES[task].columns


@dataclass
class ProbeRow:
    """One probed encoder: its method (row label), pretraining seed, source and task results."""

    method: str
    seed: int
    source: str
    architecture: str
    results: dict[str, TaskResult]
    timings: dict = field(default_factory=dict)


def _methods(rows: list[ProbeRow]) -> list[str]:
    names = sorted({r.method for r in rows})
    return sorted(names, key=lambda m: (not m.startswith(FLOOR), m))


def _floor_of(method: str, rows: list[ProbeRow]) -> list[ProbeRow]:
    arch = {r.architecture for r in rows if r.method == method}
    return [r for r in rows if r.method.startswith(FLOOR) and r.architecture in arch]


def aggregate(rows: list[ProbeRow]) -> dict[str, dict[str, dict[str, dict]]]:
    """``{method: {task: {metric: {"mean", "se", "n"}}}}`` over the method's rows (se: NaN for one row)."""
    out: dict = {}
    for method in _methods(rows):
        mine = [r for r in rows if r.method == method]
        for task in task_order():
            got = [r.results[task].metrics for r in mine if task in r.results]
            if not got:
                continue
            for metric in got[0]:
                out.setdefault(method, {}).setdefault(task, {})[metric] = mean_se([g[metric] for g in got])
    return out


def bootstrap_gaps(rows: list[ProbeRow], n_boot: int = 1000, seed: int = 0,
                   unit: str = "house") -> dict[str, dict[str, dict]]:
    """``{method: {task: {"gap", "lo", "hi"}}}``: each method's gap to its random-init floor (same
    architecture) on the task's primary metric, with a 95% bootstrap interval (see the module doc).

    Args:
        unit: what is resampled among the test items: ``house`` (clusters; the honest choice) or
            ``item`` (every frame independent; too narrow, kept for comparison).
    """
    if unit not in ("house", "item"):
        raise ValueError(f"unit must be house or item, not {unit!r}")
    rng = np.random.default_rng(seed)
    out: dict = {}
    for task in task_order():
        have = [r for r in rows if task in r.results]
        if not have:
            continue
        first = have[0].results[task]
        members = cluster_members(first.groups if unit == "house" else None, first.n_items)
        pairs = {m: ([r for r in have if r.method == m], [r for r in _floor_of(m, have)])
                 for m in _methods(have) if not m.startswith(FLOOR)}
        pairs = {m: p for m, p in pairs.items() if p[0] and p[1]}
        if not pairs:
            continue
        index = {id(r): k for k, r in enumerate(have)}
        boots = {m: np.zeros(n_boot) for m in pairs}
        for b in range(n_boot):
            idx = resample_items(members, rng)
            vals = np.array([r.results[task].primary(task, idx) for r in have])
            for m, (mine, floor) in pairs.items():
                boots[m][b] = (vals[[index[id(mine[i])] for i in draw(len(mine), rng)]].mean()
                               - vals[[index[id(floor[i])] for i in draw(len(floor), rng)]].mean())
        for m, (mine, floor) in pairs.items():
            gap = (np.mean([r.results[task].primary(task) for r in mine])
                   - np.mean([r.results[task].primary(task) for r in floor]))
            lo, hi = interval(boots[m])
            out.setdefault(m, {})[task] = {"metric": PRIMARY[task], "gap": float(gap), "lo": lo, "hi": hi,
                                           "n_boot": n_boot, "unit": unit, "clusters": len(members)}
    return out


def row_intervals(row: ProbeRow, n_boot: int = 1000, seed: int = 0) -> dict[str, tuple[float, float]]:
    """``{task: (lo, hi)}``: the 95% cluster-bootstrap interval of one encoder's primary metric on
    each task (test houses resampled, the unit :func:`bootstrap_gaps` uses)."""
    rng = np.random.default_rng(seed)
    out = {}
    for task in task_order():
        if task not in row.results:
            continue
        res = row.results[task]
        members = cluster_members(res.groups, res.n_items)
        out[task] = interval(np.array([res.primary(task, resample_items(members, rng)) for _ in range(n_boot)]))
    return out


def _fmt(agg: dict | None) -> str:
    if agg is None:
        return "-"
    se = "" if agg["se"] != agg["se"] else f" ({agg['se']:.3f})"
    return f"{agg['mean']:.3f}{se}"


def _tasks(agg: dict) -> list[str]:
    return [t for t in task_order() if any(t in v for v in agg.values())]


def verdicts(gaps: dict, tasks: list[str]) -> list[str]:
    """One plain sentence per task: which methods' intervals exclude 0, or that none does."""
    lines = []
    for task in tasks:
        if task not in PRIMARY:
            continue
        got = {m: g[task] for m, g in gaps.items() if task in g}
        if not got:
            continue
        above = [m for m, g in got.items() if g["lo"] > 0]
        below = [m for m, g in got.items() if g["hi"] < 0]
        if not above and not below:
            lines.append(f"- {task} ({PRIMARY[task]}): no method differs from {FLOOR} "
                         "(every 95% interval holds 0).")
            continue
        parts = ([f"above {FLOOR}: {', '.join(above)}"] if above else []) + \
                ([f"below {FLOOR}: {', '.join(below)}"] if below else [])
        rest = [m for m in got if m not in above + below]
        lines.append(f"- {task} ({PRIMARY[task]}): " + "; ".join(parts)
                     + (f"; no difference: {', '.join(rest)}" if rest else "") + ".")
    return lines


def markdown_table(rows: list[ProbeRow], gaps: dict, chance: dict | None = None) -> str:
    """The probe table, the gap table and the verdicts as Markdown."""
    agg = aggregate(rows)
    tasks = _tasks(agg)
    cols = [(t, m, h) for t in tasks for m, h in columns(t)]
    lines = ["| method | encoders | " + " | ".join(h for _, _, h in cols) + " |", "|" + "---|" * (len(cols) + 2)]
    for method in _methods(rows):
        n = sum(r.method == method for r in rows)
        lines.append(f"| {method} | {n} | " + " | ".join(_fmt(agg[method].get(t, {}).get(m)) for t, m, _ in cols)
                     + " |")
    if chance:
        lines.append("| chance | - | " + " | ".join(f"{chance[t]:.3f}" if m == PRIMARY[t] and t in chance else "-"
                                                    for t, m, _ in cols) + " |")
    lines += ["", "Mean (standard error) over the encoders of a method (pretraining seeds; random-init: "
              "initialisation seeds). Linear probes on frozen features; fit and early stopping on val houses, "
              "numbers on test houses.", ""]
    gap_tasks = [t for t in tasks if any(t in g for g in gaps.values())]
    if gap_tasks:
        lines.append("| gap to " + FLOOR + " (95% CI) | " + " | ".join(f"{t} {PRIMARY[t]}" for t in gap_tasks) + " |")
        lines.append("|" + "---|" * (len(gap_tasks) + 1))
        for method in (m for m in _methods(rows) if m in gaps):
            cells = []
            for t in gap_tasks:
                g = gaps[method].get(t)
                cells.append("-" if g is None else f"{g['gap']:+.3f} [{g['lo']:+.3f}, {g['hi']:+.3f}]")
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        lines += ["", "95% intervals: bootstrap over test houses (all frames of a drawn house; the same houses "
                  "for both rows) and over each row's seeds.", ""] + verdicts(gaps, gap_tasks)
    return "\n".join(lines)


def csv_table(rows: list[ProbeRow], gaps: dict) -> str:
    """One CSV line per (method, task, metric): mean, se, n, and for primary metrics the gap and its CI."""
    agg = aggregate(rows)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "task", "metric", "mean", "se", "n", "gap_to_random_init", "ci_lo", "ci_hi"])
    for method in _methods(rows):
        for task in _tasks(agg):
            for metric, a in agg[method].get(task, {}).items():
                g = gaps.get(method, {}).get(task) if metric == PRIMARY[task] else None
                w.writerow([method, task, metric, f"{a['mean']:.6f}", "" if a["se"] != a["se"] else f"{a['se']:.6f}",
                            a["n"]] + ([f"{g['gap']:.6f}", f"{g['lo']:.6f}", f"{g['hi']:.6f}"] if g else ["", "", ""]))
    return buf.getvalue()


def results_record(row: ProbeRow) -> dict:
    """``{task: {"kind", "metrics", "info"}}`` of a row, as JSON (the arrays stay out)."""
    return {t: {"kind": res.kind, "metrics": res.metrics, "info": {k: v for k, v in res.info.items() if k != "columns"}}
            for t, res in row.results.items()}


def write_report(out_dir: str | Path, rows: list[ProbeRow], gaps: dict, chance: dict | None = None,
                 extra: dict | None = None) -> dict[str, Path]:
    """``probe_results.{md,csv,json}`` in ``out_dir``; the JSON also holds every encoder's own numbers."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {k: out_dir / f"probe_results.{k}" for k in ("md", "csv", "json")}
    paths["md"].write_text(markdown_table(rows, gaps, chance) + "\n")
    paths["csv"].write_text(csv_table(rows, gaps))
    per_encoder = [{"method": r.method, "seed": r.seed, "source": r.source, "architecture": r.architecture,
                    "timings": r.timings,
                    "results": results_record(r)} for r in rows]
    data = {"aggregate": aggregate(rows), "gaps": gaps, "chance": chance or {}, "encoders": per_encoder,
            **(extra or {})}
    paths["json"].write_text(json.dumps(data, indent=2, default=float) + "\n")
    return paths
