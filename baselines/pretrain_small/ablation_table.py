"""The ablation table of baselines/pretrain_small/README.md from run directories.

    python baselines/pretrain_small/ablation_table.py runs/pretrain_ablation runs/pretrain_study

Per variant: each run's columns averaged over the last 20% of its first 15,360 frames (frames in
(12288, 15360]), then mean (standard error) over seeds 0 and 1. The reference ("defaults") is the
first 60 updates of the study's crl runs of seeds 0 and 1.
"""

from __future__ import annotations

import csv
import statistics as st
import sys
from pathlib import Path

KEYS = ("episode_tiles_visited", "episode_length", "act_STOP", "contrastive_loss", "crl_reward_rollout",
        "crl_reward_heldout", "crl_reward_aug_std", "crl_reward_frame_std", "same_frame", "pitch_at_limit")
LO, HI = 12288, 15360


def tail_means(run: Path) -> dict[str, float]:
    rows = [r for r in csv.DictReader(open(run / "metrics.csv")) if LO < float(r["frames"]) <= HI]
    out = {}
    for k in KEYS:
        vals = [float(r[k]) for r in rows if r.get(k) not in ("", None)]
        if vals:
            out[k] = st.mean(vals)
    return out


def cell(vals: list[float]) -> str:
    if not vals:
        return "-"
    se = st.stdev(vals) / len(vals) ** 0.5 if len(vals) > 1 else float("nan")
    return f"{st.mean(vals):.3f} ({se:.3f})"


def main(ablation: Path, study: Path) -> None:
    variants = {"defaults (study, first 60 updates)": [study / "crl-s0", study / "crl-s1"]}
    for d in sorted(p for p in ablation.iterdir() if p.is_dir()):
        variants[d.name] = sorted(r for r in d.iterdir() if (r / "encoder" / "manifest.json").exists())
    print("| variant | runs | " + " | ".join(KEYS) + " |")
    print("|---|---:|" + "---:|" * len(KEYS))
    for name, runs in variants.items():
        per = [tail_means(r) for r in runs]
        print(f"| {name} | {len(runs)} | " + " | ".join(cell([p[k] for p in per if k in p]) for k in KEYS) + " |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
