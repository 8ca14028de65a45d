"""The paper's Table 2 layout from imitation cells (:mod:`crl_bench.harness.imitation`).

One table per task; rows are (learner, method), the controls included (``random-agent``,
``blind``, ``random-init``, and ``<method> (shuffled)``: the trained cell evaluated with shuffled
instructions), column groups are the evaluation splits (InstructionNav: ``val_seen`` and
``val_unseen``) with SPL, Success, nDTW, SDTW, OracleSuccess and DistanceToGoal (ObjectNav and
ImageNav: SPL, SoftSPL, Success, DistanceToGoal), each entry ``mean (standard error)`` over seeds
(:func:`crl_bench.harness.tables.aggregate`). A second table, :func:`il_gaps`, answers "do the words
and the pixels matter?": each trained row minus its controls (its own policies with shuffled
instructions, paired by seed; the same learner's ``blind`` row, standard errors combined). Written
as ``il_results.{md,csv,json}`` beside the RL tables' ``results.*``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from crl_bench.bootstrap import mean_se
from crl_bench.harness.imitation import BLIND, IL_CONTROLS, NO_LEARNER, SCRATCH, SHUFFLED
from crl_bench.harness.tables import _fmt, aggregate

__all__ = ["IL_COLUMNS", "GAP_METRICS", "il_groups", "il_gaps", "gaps_markdown", "il_markdown", "il_csv",
           "write_il_tables"]

IL_COLUMNS = {"spl": "SPL", "softspl": "SoftSPL", "success": "Success", "ndtw": "nDTW", "sdtw": "SDTW",
              "oracle_success": "OracleSuccess", "distance_to_goal": "DistanceToGoal"}
"""The table's metrics, in column order, and their headers (each shown where the cells have it)."""
LEARNER_ORDER = (NO_LEARNER, "bc", "dagger")
GAP_METRICS = ("spl", "success", "ndtw")
"""The metrics of the gaps to the controls (each where the cells have it)."""


def _row_order(key: tuple[str, str]) -> tuple:
    learner, method = key
    base = method.removesuffix(f" ({SHUFFLED})")
    return (LEARNER_ORDER.index(learner) if learner in LEARNER_ORDER else len(LEARNER_ORDER), learner,
            base in IL_CONTROLS, base != SCRATCH, base, method != base)


def il_groups(cells: list[dict]) -> dict[str, dict[tuple[str, str], dict[str, list[dict]]]]:
    """``{task: {(learner, row): {split: [per-seed metrics]}}}``; a cell's shuffled evaluation is the
    row ``<method> (shuffled)``."""
    out: dict = {}
    for c in cells:
        rows = {c["method"]: c["splits"]}
        if SHUFFLED in c:
            rows[f"{c['method']} ({SHUFFLED})"] = c[SHUFFLED]
        for row, splits in rows.items():
            for split, metrics in splits.items():
                out.setdefault(c["task"], {}).setdefault((c["learner"], row), {}).setdefault(split, []).append(metrics)
    return out


def _layout(groups: dict) -> tuple[list, list[str], list[str]]:
    rows = sorted(groups, key=_row_order)
    splits = sorted({s for g in groups.values() for s in g})
    have = {m for g in groups.values() for ms in g.values() for d in ms for m in d}
    return rows, splits, [m for m in IL_COLUMNS if m in have]


def il_gaps(cells: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    """``{"task/learner/method/split/control": {metric: {mean, se, n}}}``: each trained row minus
    ``shuffled`` (the per-seed differences of each cell's two evaluations) and minus ``blind`` (the
    difference of the two rows' means, ``se`` the root of the sum of their squared standard errors,
    NaN when either has one seed; ``n`` the fewer seeds) over :data:`GAP_METRICS`."""
    by_row: dict = {}
    for c in cells:
        by_row.setdefault((c["task"], c["learner"], c["method"]), []).append(c)
    out: dict = {}
    for (task, learner, method), group in sorted(by_row.items()):
        if method in IL_CONTROLS:
            continue
        blind = by_row.get((task, learner, BLIND), [])
        for split in sorted({s for c in group for s in c["splits"]}):
            mine = [c["splits"][split] for c in group if split in c["splits"]]
            paired = [(c["splits"][split], c[SHUFFLED][split]) for c in group
                      if split in c["splits"] and split in c.get(SHUFFLED, {})]
            base = [c["splits"][split] for c in blind if split in c["splits"]]
            for control, gap in ((SHUFFLED, _paired_gap(paired)), (BLIND, _unpaired_gap(mine, base))):
                if gap:
                    out[f"{task}/{learner}/{method}/{split}/{control}"] = gap
    return out


def _paired_gap(pairs: list[tuple[dict, dict]]) -> dict:
    return {m: mean_se([a[m] - b[m] for a, b in pairs]) for m in GAP_METRICS
            if pairs and all(m in a and m in b for a, b in pairs)}


def _unpaired_gap(mine: list[dict], base: list[dict], metrics: tuple[str, ...] = GAP_METRICS) -> dict:
    a, b = aggregate(mine, metrics), aggregate(base, metrics)
    return {m: {"mean": a[m]["mean"] - b[m]["mean"], "se": (a[m]["se"] ** 2 + b[m]["se"] ** 2) ** 0.5,
                "n": min(a[m]["n"], b[m]["n"])} for m in metrics if m in a and m in b}


def gaps_markdown(gaps: dict) -> str:
    """:func:`il_gaps` as a Markdown table (one row per task, learner, method and split)."""
    if not gaps:
        return ""
    rows = sorted({k.rsplit("/", 1)[0] for k in gaps},
                  key=lambda k: (k.split("/")[0], _row_order((k.split("/")[1], k.split("/")[2])), k.split("/")[3]))
    cols = [(c, m) for c in (SHUFFLED, BLIND) for m in GAP_METRICS if any(k.endswith("/" + c) and m in v
                                                                         for k, v in gaps.items())]
    lines = ["**Gaps to the controls** (the row minus the control: `shuffled`, its own policies evaluated with "
             "shuffled instructions, paired by seed; `blind`, the same learner's blind row, standard errors "
             "combined)", "", "| task | learner | method | split | " + " | ".join(
                 f"{IL_COLUMNS[m]} - {c}" for c, m in cols) + " |", "|" + "---|" * (4 + len(cols))]
    for r in rows:
        cells = [_fmt(gaps.get(f"{r}/{c}"), m) for c, m in cols]
        lines.append("| " + " | ".join(r.split("/") + cells) + " |")
    return "\n".join(lines)


def il_markdown(cells: list[dict]) -> str:
    """Table 2 as Markdown, one table per task, with a note on the rows."""
    parts, seeds = [], set()
    for task, groups in sorted(il_groups(cells).items()):
        rows, splits, cols = _layout(groups)
        header = ["learner", "method"] + [f"{s} {IL_COLUMNS[m]}" for s in splits for m in cols]
        lines = [f"**{task}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for learner, row in rows:
            aggs = {s: aggregate(groups[(learner, row)].get(s, []), tuple(cols)) for s in splits}
            seeds |= {len(v) for v in groups[(learner, row)].values()}
            lines.append("| " + " | ".join(["-" if learner == NO_LEARNER else learner, row]
                                           + [_fmt(aggs[s] or None, m) for s in splits for m in cols]) + " |")
        parts.append("\n".join(lines))
    note = (f"Mean (standard error) over {', '.join(map(str, sorted(seeds)))} seed(s); DistanceToGoal in metres. "
            "scratch: the encoder trained end to end with the policy (every other encoder frozen). "
            "Controls: random-agent (uniform random actions), blind (visual features zeroed in training and "
            "evaluation), random-init (a frozen freshly initialised encoder), `(shuffled)` (the trained policy "
            "evaluated with each episode's instruction replaced by another episode's).")
    gaps = gaps_markdown(il_gaps(cells))
    return "\n\n".join(parts + [note] + ([gaps] if gaps else []))


def il_csv(cells: list[dict]) -> str:
    """Table 2 as CSV: one row per (task, learner, method, split) with mean, se and n of each metric."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["task", "learner", "method", "split", "n_seeds"]
               + [f"{m}_{s}" for m in IL_COLUMNS for s in ("mean", "se")])
    for task, groups in sorted(il_groups(cells).items()):
        rows, splits, _ = _layout(groups)
        for learner, row in rows:
            for split in splits:
                ms = groups[(learner, row)].get(split)
                if not ms:
                    continue
                agg = aggregate(ms, tuple(IL_COLUMNS))
                w.writerow([task, learner, row, split, len(ms)]
                           + [f"{agg[m][s]:.6f}" if m in agg else "" for m in IL_COLUMNS for s in ("mean", "se")])
    return buf.getvalue()


def write_il_tables(cells: list[dict], out_dir: Path) -> dict[str, Path]:
    """``il_results.md``, ``il_results.csv`` and ``il_results.json`` (``{"task/learner/method/split":
    {metric: {mean, se, n}}}``, and :func:`il_gaps` under ``gaps/``) in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {k: out_dir / f"il_results.{k}" for k in ("md", "csv", "json")}
    paths["md"].write_text(il_markdown(cells) + "\n")
    paths["csv"].write_text(il_csv(cells))
    data = {f"{task}/{learner}/{row}/{split}": aggregate(ms, tuple(IL_COLUMNS))
            for task, groups in sorted(il_groups(cells).items())
            for (learner, row), by_split in groups.items() for split, ms in sorted(by_split.items())}
    data.update({f"gaps/{k}": v for k, v in il_gaps(cells).items()})
    paths["json"].write_text(json.dumps(data, indent=2))
    return paths
