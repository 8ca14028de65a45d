"""The paper's Table 2 layout from imitation cells (:mod:`crl_bench.harness.imitation`).

One table per task; rows are (learner, method), the controls included (``random-agent``,
``blind``, ``random-init``, and ``<method> (shuffled)``: the trained cell evaluated with shuffled
instructions), column groups are the evaluation splits (InstructionNav: ``val_seen`` and
``val_unseen``) with SPL, Success, nDTW, SDTW, OracleSuccess and DistanceToGoal (ObjectNav and
ImageNav: SPL, SoftSPL, Success, DistanceToGoal), each entry ``mean (standard error)`` over seeds
(:func:`crl_bench.harness.tables.aggregate`). Written as ``il_results.{md,csv,json}`` beside the RL
tables' ``results.*``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from crl_bench.harness.imitation import IL_CONTROLS, NO_LEARNER, SCRATCH, SHUFFLED
from crl_bench.harness.tables import _fmt, aggregate

__all__ = ["IL_COLUMNS", "il_groups", "il_markdown", "il_csv", "write_il_tables"]

IL_COLUMNS = {"spl": "SPL", "softspl": "SoftSPL", "success": "Success", "ndtw": "nDTW", "sdtw": "SDTW",
              "oracle_success": "OracleSuccess", "distance_to_goal": "DistanceToGoal"}
"""The table's metrics, in column order, and their headers (each shown where the cells have it)."""
LEARNER_ORDER = (NO_LEARNER, "bc", "dagger")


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
    return "\n\n".join(parts + [note])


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
    {metric: {mean, se, n}}}``) in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {k: out_dir / f"il_results.{k}" for k in ("md", "csv", "json")}
    paths["md"].write_text(il_markdown(cells) + "\n")
    paths["csv"].write_text(il_csv(cells))
    data = {f"{task}/{learner}/{row}/{split}": aggregate(ms, tuple(IL_COLUMNS))
            for task, groups in sorted(il_groups(cells).items())
            for (learner, row), by_split in groups.items() for split, ms in sorted(by_split.items())}
    paths["json"].write_text(json.dumps(data, indent=2))
    return paths
