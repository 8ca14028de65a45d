"""Does novelty pay? The CRL reward on the houses being explored minus that on held-out houses.

For each run: the mean of ``crl_reward_rollout - crl_reward_heldout`` over the update rows of each
fifth of training (by frames); then, per method, the mean (standard error) over its seeds. A
negative gap means the model finds the kept (revisited) houses' frames more familiar than frames of
houses it never saw. Prints a Markdown table; a method whose runs log no CRL reward (rnd,
pointnav: no SimCLR model of their own) is left out, and one seed has no standard error ("–").

Usage: python baselines/pretrain_small/novelty.py baselines/pretrain_medium/study/{crl,random}-s*
"""

from __future__ import annotations

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

PARTS = 5


def gaps_by_part(run: Path) -> list[float]:
    """The run's mean rollout-minus-held-out reward in each fifth of its training frames."""
    rows = [r for r in csv.DictReader(open(run / "metrics.csv"))
            if r.get("crl_reward_rollout") not in (None, "") and r.get("crl_reward_heldout") not in (None, "")]
    total = json.loads((run / "config.json").read_text())["total_frames"]
    parts: list[list[float]] = [[] for _ in range(PARTS)]
    for r in rows:
        k = min(PARTS - 1, int(float(r["frames"]) / total * PARTS))
        parts[k].append(float(r["crl_reward_rollout"]) - float(r["crl_reward_heldout"]))
    return [float(np.mean(p)) if p else float("nan") for p in parts]


def main(runs: list[str]) -> str:
    by_method: dict[str, list[list[float]]] = defaultdict(list)
    for run in map(Path, runs):
        method = json.loads((run / "config.json").read_text())["method"]
        gaps = gaps_by_part(run)
        if not all(np.isnan(gaps)):
            by_method[method].append(gaps)
    head = "| method | seeds | " + " | ".join(f"fifth {k + 1}" for k in range(PARTS)) + " |"
    lines = [head, "|---|---:|" + "---:|" * PARTS]
    for method, gaps in sorted(by_method.items()):
        a = np.array(gaps)
        se = a.std(axis=0, ddof=1) / np.sqrt(len(a)) if len(a) > 1 else np.full(PARTS, np.nan)
        cells = " | ".join(f"{m:+.4f} ({'–' if np.isnan(s) else format(s, '.4f')})" for m, s in zip(a.mean(axis=0), se))
        lines.append(f"| {method} | {len(a)} | {cells} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(sys.argv[1:]))
