"""Wall time of each imitation cell of a study, per (task, learner, method): the seconds of training
and of the whole cell (training and evaluation) that ``cell.json`` records, mean and max over seeds,
against issue 15's targets (BC <= 10 min, DAgger <= 20 min per cell on the 2-core CPU).

Usage: python baselines/instruction_small/cell_times.py CELLS_DIR [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

TARGET_S = {"bc": 600, "dagger": 1200}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cells", type=Path)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    groups: dict = {}
    for f in sorted(args.cells.rglob("cell.json")):
        d = json.loads(f.read_text())
        groups.setdefault((d["task"], d["learner"], d["method"]), []).append(d)
    lines = ["| task | learner | method | seeds | train s, mean (max) | cell s, mean (max) | target s |",
             "|---|---|---|---:|---:|---:|---:|"]
    for (task, learner, method), cells in sorted(groups.items()):
        train = [c["train_s"] for c in cells if c.get("train_s") is not None]
        wall = [c["wall_s"] for c in cells]
        tr = f"{sum(train) / len(train):.0f} ({max(train):.0f})" if train else "-"
        lines.append(f"| {task} | {learner} | {method} | {len(cells)} | {tr} | "
                     f"{sum(wall) / len(wall):.0f} ({max(wall):.0f}) | {TARGET_S.get(learner, '-')} |")
    text = "\n".join(lines) + "\n"
    if args.out:
        args.out.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
