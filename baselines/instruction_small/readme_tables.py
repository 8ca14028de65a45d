"""The README's tables (sections 2 and 3) from ``il_results.json``: InstructionNav's Table 2 with a
subset of the columns (SPL, Success and nDTW on both splits) and the ObjectNav / ImageNav BC rows,
mean (standard error) over seeds, a row's seeds in its last column (one seed: the value alone).
``il_results.md`` keeps every column; this prints what the README shows, so the two never drift.

Usage: python baselines/instruction_small/readme_tables.py [baselines/instruction_small/il_results.json]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from differences import ORDER  # this folder's script, beside this one

COLUMNS = {"instructionnav": [(s, m) for s in ("val_seen", "val_unseen") for m in ("spl", "success", "ndtw")],
           "objectnav": [("test", m) for m in ("spl", "softspl", "success", "distance_to_goal")],
           "imagenav": [("test", m) for m in ("spl", "softspl", "success", "distance_to_goal")]}
NAMES = {"spl": "SPL", "softspl": "SoftSPL", "success": "Success", "ndtw": "nDTW", "distance_to_goal": "DistanceToGoal"}
SHUFFLED = " (shuffled)"


def cell(stat: dict | None) -> str:
    """``mean (se)``, or the mean alone for one seed, or ``-`` when missing."""
    if stat is None:
        return "-"
    return f"{stat['mean']:.3f}" if stat["n"] < 2 else f"{stat['mean']:.3f} ({stat['se']:.3f})"


def table(results: dict, task: str) -> str:
    """One task's Markdown table, rows in :data:`ORDER` (each method's shuffled row after it)."""
    cols = COLUMNS[task]
    rows = {}
    for key, stats in results.items():
        if key.startswith("gaps/"):
            continue
        t, learner, method, split = key.split("/")
        if t == task:
            rows.setdefault((learner, method), {})[split] = stats
    rank = {m: i for i, m in enumerate(ORDER)}
    learners = {"none": 0, "bc": 1, "dagger": 2}

    def order(key):
        learner, method = key
        base = method.removesuffix(SHUFFLED)
        return learners.get(learner, 3), rank.get(base, len(ORDER)), base, method.endswith(SHUFFLED)

    head = ["learner", "method"] + [f"{s} {NAMES[m]}" for s, m in cols] + ["seeds"]
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
    for learner, method in sorted(rows, key=order):
        by_split = rows[(learner, method)]
        values = [cell(by_split.get(s, {}).get(m)) for s, m in cols]
        seeds = max(by_split[s]["spl"]["n"] for s in by_split)
        lines.append(f"| {'-' if learner == 'none' else learner} | {method} | " + " | ".join(values) + f" | {seeds} |")
    return "\n".join(lines)


def main() -> None:
    path = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).with_name("il_results.json"))
    results = json.loads(path.read_text())
    for task in COLUMNS:
        print(f"**{task}**\n\n{table(results, task)}\n")


if __name__ == "__main__":
    main()
