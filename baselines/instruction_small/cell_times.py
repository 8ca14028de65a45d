"""Wall time of each imitation cell of a study, per (task, learner, method): the seconds of training
and of the whole cell (training and evaluation) that ``cell.json`` records, mean and max over seeds,
against the imitation study's targets (BC <= 10 min, DAgger <= 20 min per cell on the 2-core CPU).

Usage: python baselines/instruction_small/cell_times.py CELLS_DIR [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path

TARGET_S = {"bc": 600, "dagger": 1200}


def finished_cells(cells_dir: Path) -> Iterator[tuple[Path, dict]]:
    """Each finished cell under ``cells_dir``: its directory and its ``cell.json``, in path order."""
    for f in sorted(cells_dir.rglob("cell.json")):
        yield f.parent, json.loads(f.read_text())


def emit(lines: list[str], out: Path | None) -> None:
    """Print a Markdown table's lines, and write them to ``out`` when given."""
    text = "\n".join(lines) + "\n"
    if out:
        out.write_text(text)
    print(text, end="")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cells", type=Path)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    groups: dict = {}
    for _, d in finished_cells(args.cells):
        groups.setdefault((d["task"], d["learner"], d["method"]), []).append(d)
    lines = ["| task | learner | method | seeds | train s, mean (max) | cell s, mean (max) | target s |",
             "|---|---|---|---:|---:|---:|---:|"]
    for (task, learner, method), cells in sorted(groups.items()):
        train = [c["train_s"] for c in cells if c.get("train_s") is not None]
        wall = [c["wall_s"] for c in cells]
        tr = f"{sum(train) / len(train):.0f} ({max(train):.0f})" if train else "-"
        lines.append(f"| {task} | {learner} | {method} | {len(cells)} | {tr} | "
                     f"{sum(wall) / len(wall):.0f} ({max(wall):.0f}) | {TARGET_S.get(learner, '-')} |")
    emit(lines, args.out)


if __name__ == "__main__":
    main()
