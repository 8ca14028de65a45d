"""The README's tables (sections 2 and 3) from the kept cells: InstructionNav's Table 2 with a
subset of the columns (SPL, Success and nDTW on both splits) and the ObjectNav / ImageNav BC rows,
mean (standard error) over seeds, a row's seeds in its last column (one seed: the value alone),
rows in :data:`differences.ORDER`. The rows and their numbers are the project's
(:func:`crl_bench.harness.il_tables.il_groups`, ``aggregate``, ``_fmt``): ``il_results.md``
keeps every column; this prints what the README shows, so the two never drift.

Usage: python baselines/instruction_small/readme_tables.py [CELLS_DIR]  (default: study/cells beside it)
"""

from __future__ import annotations

import sys
from pathlib import Path

from cell_times import finished_cells  # this folder's scripts, beside this one
from differences import ORDER

from crl_bench.harness.il_tables import IL_COLUMNS, LEARNER_ORDER, il_groups
from crl_bench.harness.imitation import NO_LEARNER, SHUFFLED
from crl_bench.harness.tables import _fmt, aggregate

COLUMNS = {"instructionnav": [(s, m) for s in ("val_seen", "val_unseen") for m in ("spl", "success", "ndtw")],
           "objectnav": [("test", m) for m in ("spl", "softspl", "success", "distance_to_goal")],
           "imagenav": [("test", m) for m in ("spl", "softspl", "success", "distance_to_goal")]}
"""The README's columns per task: (split, metric)."""


def _order(key: tuple[str, str]) -> tuple:
    """Learner, then :data:`ORDER` (other methods after, by name), each method's shuffled row after it."""
    learner, method = key
    base = method.removesuffix(f" ({SHUFFLED})")
    rank = ORDER.index(base) if base in ORDER else len(ORDER)
    return LEARNER_ORDER.index(learner) if learner in LEARNER_ORDER else len(LEARNER_ORDER), rank, base, method != base


def table(groups: dict, task: str) -> str:
    """One task's Markdown table from its :func:`il_groups` entry."""
    cols = COLUMNS[task]
    head = ["learner", "method"] + [f"{s} {IL_COLUMNS[m]}" for s, m in cols] + ["seeds"]
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
    for learner, method in sorted(groups, key=_order):
        by_split = groups[(learner, method)]
        values = [_fmt(aggregate(by_split.get(s, []), (m,)) or None, m) for s, m in cols]
        seeds = max(len(v) for v in by_split.values())
        lines.append(f"| {'-' if learner == NO_LEARNER else learner} | {method} | " + " | ".join(values)
                     + f" | {seeds} |")
    return "\n".join(lines)


def main() -> None:
    cells_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_name("study") / "cells"
    groups = il_groups([cell for _, cell in finished_cells(cells_dir)])
    for task in COLUMNS:
        print(f"**{task}**\n\n{table(groups[task], task)}\n")


if __name__ == "__main__":
    main()
