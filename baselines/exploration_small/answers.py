"""The exploration study's comparisons, from the held-out evaluation's episode files and the training
curves' summary: each row against each random protocol, on the paper's tiles, 1 m swept cells and
seen floor; the gap, its standard error two ways, and the smallest gap the seeds could detect.

- ``seeds``: a row's mean over its runs (seeds), SE over runs; a reference agent (one run) has its SE
  over houses; the gap's SE is the two combined (sqrt of the sum of squares).
- ``paired``: per house, the row's mean over its runs minus the reference's, then mean and SE over
  the houses (the same start poses for every row, so house-to-house spread cancels).
- ``detectable``: 2 x the combined SE, as a share of the row's mean (a gap below it is
  within the noise of this many seeds and houses).

    python baselines/exploration_small/answers.py EVAL [FIGURE3_SUMMARY.json] > answers.md
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

METRICS = ("endpoint_tiles", "swept_cells_1m", "seen_share")
REFERENCES = ("random", "random-stop")
"""What every row is compared with (a variant of crl, ``crl [...]``, with crl too)."""


def house(episode_id: str) -> str:
    return episode_id.rsplit("-", 2)[-2]


def load(eval_dir: Path) -> dict[str, list[dict[str, dict[str, float]]]]:
    """``{label: [per run: {house: {metric: value}}]}`` from the evaluation's parts and episode files."""
    out: dict[str, list] = defaultdict(list)
    for part in sorted((eval_dir / "parts").glob("*.json")):
        label, _ = json.loads(part.read_text())
        per_house = {}
        for line in open(eval_dir / "episodes" / f"{part.stem}.jsonl"):
            r = json.loads(line)
            per_house[house(r["episode_id"])] = {m: float(r[m]) for m in METRICS}
        out[label].append(per_house)
    return out


def row_stats(runs: list[dict], metric: str) -> tuple[float, float, np.ndarray]:
    """(mean, SE: over runs if several else over houses, per-house means over runs)."""
    houses = sorted(runs[0])
    per_run = np.array([[r[h][metric] for h in houses] for r in runs])
    per_house = per_run.mean(axis=0)
    if len(runs) > 1:
        means = per_run.mean(axis=1)
        return float(means.mean()), float(means.std(ddof=1) / np.sqrt(len(means))), per_house
    return float(per_house.mean()), float(per_house.std(ddof=1) / np.sqrt(len(houses))), per_house


def main(eval_dir: Path, summary: Path | None) -> None:
    data = load(eval_dir)
    rows = [label for label in data if label not in REFERENCES and label != "forward-plus"]
    print(f"Held-out evaluation ({eval_dir}): {len(next(iter(data.values()))[0])} val houses, 500 steps; "
          "runs per row: " + ", ".join(f"{k} {len(v)}" for k, v in data.items()) + ".\n")
    print("| row | vs | metric | row mean (SE) | reference mean (SE) | gap | SE, seeds | 2 SE / row mean | "
          "paired gap (SE over houses) |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|")
    for label in rows:
        for ref in REFERENCES + (("crl",) if label.startswith("crl [") and "crl" in data else ()):
            for m in METRICS:
                a, sa, ha = row_stats(data[label], m)
                b, sb, hb = row_stats(data[ref], m)
                se = float(np.hypot(sa, sb))
                d = ha - hb
                pse = float(d.std(ddof=1) / np.sqrt(len(d)))
                print(f"| {label} | {ref} | {m} | {a:.3f} ({sa:.3f}) | {b:.3f} ({sb:.3f}) | {a - b:+.3f} | {se:.3f} | "
                      f"{2 * se / a:.0%} | {d.mean():+.3f} ({pse:.3f}) |")
    if summary is not None and summary.is_file():
        s = json.loads(summary.read_text())
        print("\nTraining (last 20% of each run's updates, 250-step episodes; mean (SE over runs)):\n")
        print("| method | runs | endpoint tiles per episode | 2 SE / mean |")
        print("|---|---:|---:|---:|")
        for name, v in s.items():
            t = v.get("episode_endpoint_tiles") or v.get("episode_tiles_visited")  # older runs' name
            if t:
                se = t["se"] if t.get("se") is not None else float("nan")
                print(f"| {name} | {v['runs']} | {t['mean']:.2f} ({se:.2f}) | {2 * se / t['mean']:.0%} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else None)
