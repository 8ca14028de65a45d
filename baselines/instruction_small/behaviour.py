"""How the imitation agents of a study behave, from each cell's evaluation records
(``episodes_<split>.jsonl``: the actions and positions of every step): per (task, learner, method,
split), mean (standard error over seeds) of

- ``blocked_forward``: share of MOVE_FORWARD steps that did not move the agent (it walked into a
  wall or an object; habitat's ``collisions`` count, as a share);
- ``stuck_tail``: share of an episode's steps after the agent's last move (a run of blocked moves,
  turns or looks to the step limit: the agent stopped making progress without calling STOP);
- ``called_stop``: share of episodes that end by STOP before the step limit;
- ``steps`` and ``path_length`` (metres), the action histogram (share of each action).

With ``--write``, each cell's summary is also written beside it (``behaviour.json``) so that a kept
study (``collect.sh``, which keeps only small files) still has it.

Usage: python baselines/instruction_small/behaviour.py CELLS_DIR [--out FILE.md] [--write]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cell_times import emit, finished_cells  # this folder's script, beside this one

from crl_bench.embodiment import ACTION_NAMES, MOVE_FORWARD, STOP
from crl_bench.harness.tables import _fmt, aggregate


def episode_stats(rec: dict) -> dict:
    """One evaluation record's behaviour (the fields of the module docstring)."""
    actions, pos = rec["actions"], rec["positions"]
    moved = [pos[t + 1] != pos[t] for t in range(len(actions))]
    forward = [t for t, a in enumerate(actions) if a == MOVE_FORWARD]
    last_move = max((t for t, m in enumerate(moved) if m), default=-1)
    n = max(len(actions), 1)
    out = {"blocked_forward": sum(not moved[t] for t in forward) / len(forward) if forward else 0.0,
           "stuck_tail": (len(actions) - 1 - last_move) / n if actions and actions[-1] != STOP else 0.0,
           "called_stop": float(bool(actions) and actions[-1] == STOP),
           "steps": float(len(actions)), "path_length": float(rec.get("path_length", 0.0))}
    for k, name in enumerate(ACTION_NAMES):
        out[name] = sum(a == k for a in actions) / n
    return out


def cell_summary(cell_dir: Path) -> dict:
    """Per split of a cell, the mean of :func:`episode_stats` over its evaluation episodes."""
    out = {}
    for f in sorted(cell_dir.glob("episodes_*.jsonl")):
        stats = [episode_stats(json.loads(line)) for line in f.read_text().splitlines() if line.strip()]
        if stats:
            out[f.stem.removeprefix("episodes_")] = {k: sum(s[k] for s in stats) / len(stats) for k in stats[0]}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cells", type=Path)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--write", action="store_true", help="write behaviour.json into each cell")
    args = p.parse_args()
    groups: dict = {}
    for cell_dir, cell in finished_cells(args.cells):
        summary, kept = cell_summary(cell_dir), cell_dir / "behaviour.json"
        if not summary and kept.is_file():  # a kept cell
            summary = json.loads(kept.read_text())
        elif summary and args.write:
            kept.write_text(json.dumps(summary, indent=1) + "\n")
        for split, s in summary.items():
            groups.setdefault((cell["task"], cell["learner"], cell["method"], split), []).append(s)
    cols = ["blocked_forward", "stuck_tail", "called_stop", "steps", "path_length", *ACTION_NAMES]
    lines = ["| task | learner | method | split | seeds | " + " | ".join(cols) + " |",
             "|---|---|---|---|---:|" + "---:|" * len(cols)]
    for (task, learner, method, split), rows in sorted(groups.items()):
        agg = aggregate(rows, tuple(cols))
        lines.append(f"| {task} | {learner} | {method} | {split} | {len(rows)} | "
                     + " | ".join(_fmt(agg, c) for c in cols) + " |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
