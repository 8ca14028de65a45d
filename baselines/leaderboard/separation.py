"""Which evaluations earn a place in the default leaderboard suite: for each candidate, the pair of
baseline encoders it separates most, in combined standard errors over seeds.

A candidate is kept when at least one pair of frozen baseline encoders (the pretraining methods
and random-init; not the random agent, the blind policy or scratch, which are not encoders) differs
by more than 2 combined SE, sqrt(se_a^2 + se_b^2), at the suite's settings. Inputs are the studies'
committed result files (3 pretraining seeds per encoder for the probes, 3 imitation seeds of one
encoder each for the imitation cells), so the table regenerates from a clone:

    python baselines/leaderboard/separation.py > baselines/leaderboard/separation.md
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROBES = ROOT / "baselines/probe_small/probe_results.json"
IMITATION = ROOT / "baselines/instruction_small/il_results.json"
NOT_ENCODERS = ("random-agent", "blind", "scratch")
PROBE_PRIMARY = {"room_type": "balanced_accuracy", "objects": "map", "free_space": "balanced_accuracy",
                 "same_place": "recall_at_1"}
IMITATION_CANDIDATES = [("instructionnav", "val_unseen", ("spl", "success", "ndtw")),
                        ("objectnav", "test", ("spl", "softspl", "success")),
                        ("imagenav", "test", ("spl", "softspl", "success"))]


def candidates() -> list[tuple[str, dict[str, dict]]]:
    """``(evaluation, {encoder: {"mean", "se", "n"}})`` for every candidate metric."""
    out = []
    agg = json.loads(PROBES.read_text())["aggregate"]
    for task, metric in PROBE_PRIMARY.items():
        out.append((f"probe {task} {metric}", {m: agg[m][task][metric] for m in agg}))
    il = json.loads(IMITATION.read_text())
    for task, split, metrics in IMITATION_CANDIDATES:
        rows = {}
        for key, value in il.items():
            parts = key.split("/")
            if len(parts) == 4 and parts[0] == task and parts[1] == "bc" and parts[3] == split:
                rows[parts[2]] = value
        rows = {m: v for m, v in rows.items() if m not in NOT_ENCODERS and "(shuffled)" not in m}
        for metric in metrics:
            out.append((f"{task} BC {split} {metric}", {m: v[metric] for m, v in rows.items()}))
    return out


def best_pair(rows: dict[str, dict]) -> tuple[str, str, float, float]:
    """The pair with the largest gap in combined SE: ``(higher, lower, gap, gap / combined SE)``."""
    best = ("", "", 0.0, 0.0)
    for a, b in itertools.combinations(sorted(rows), 2):
        hi, lo = (a, b) if rows[a]["mean"] >= rows[b]["mean"] else (b, a)
        gap = rows[hi]["mean"] - rows[lo]["mean"]
        se = math.hypot(rows[hi]["se"], rows[lo]["se"])
        z = gap / se if se > 0 else (math.inf if gap > 0 else 0.0)
        if z > best[3]:
            best = (hi, lo, gap, z)
    return best


def main() -> None:
    print("| evaluation | encoders | best-separated pair | gap | gap / combined SE | kept |")
    print("|---|---:|---|---:|---:|---|")
    for name, rows in candidates():
        hi, lo, gap, z = best_pair(rows)
        pair = " > ".join(f"{m} {rows[m]['mean']:.3f} ({rows[m]['se']:.3f})" for m in (hi, lo))
        print(f"| {name} | {len(rows)} | {pair} | {gap:+.3f} | {z:.2f} | {'yes' if z > 2 else 'no'} |")


if __name__ == "__main__":
    main()
