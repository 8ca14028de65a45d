#!/usr/bin/env bash
# Figure 3 at `small`: collect the finished study runs of OUT (config, metrics, encoder; not the
# checkpoints) into baselines/pretrain_small/study/, then plot tiles explored over training for
# every method found there (mean and standard error over its seeds) and the last-20% summary.
# Usage: bash baselines/pretrain_small/figure3.sh [OUT=runs/pretrain_study] [BASE=baselines/pretrain_small]
# (BASE=baselines/pretrain_medium for the `medium` profile's study: runs in BASE/study, plots in BASE.)
set -euo pipefail
OUT=${1:-runs/pretrain_study}
BASE=${2:-baselines/pretrain_small}
DEST=$BASE/study
mkdir -p "$DEST"
for d in "$OUT"/*-s*/; do
  run=$(basename "$d")
  [ -f "$d/encoder/manifest.json" ] || { echo "unfinished, skipped: $d"; continue; }
  mkdir -p "$DEST/$run"
  cp "$d/config.json" "$d/metrics.csv" "$DEST/$run/"
  rm -rf "$DEST/$run/encoder" && cp -r "$d/encoder" "$DEST/$run/encoder"
done
[ -f "$OUT/wall.txt" ] && grep "exit 0" "$OUT/wall.txt" >> "$DEST/wall.txt" && sort -u -o "$DEST/wall.txt" "$DEST/wall.txt"  # finished runs only
runs=$(ls -d "$DEST"/*-s*/ | sort)
crl-bench plot-pretrain --runs $runs --out "$BASE/figure3.png" --diagnostics
