#!/usr/bin/env bash
# Collect the exploration study: the finished runs of OUT (config, metrics, encoder; not the
# checkpoints) into baselines/exploration_small/study/ (baselines/pretrain_small/figure3.sh), the
# training curves and their last-20% summary with the walker's rows beside them (Figure 3; the walker
# is the earlier small study's `random` runs, the same code path: baselines/pretrain_small/study/
# random-s*), the held-out evaluation's table and episodes, and answers.md.
# Usage: bash baselines/exploration_small/collect.sh [OUT=runs/exploration_small] [EVAL=runs/explore_eval]
set -euo pipefail
OUT=${1:-runs/exploration_small}; EVAL=${2:-runs/explore_eval}
BASE=baselines/exploration_small
bash baselines/pretrain_small/figure3.sh "$OUT" "$BASE"
runs=$(ls -d "$BASE"/study/*-s*/ baselines/pretrain_small/study/random-s*/ | sort)
crl-bench plot-pretrain --runs $runs --out "$BASE/figure3.png" --diagnostics
mkdir -p "$BASE/heldout"
cp "$EVAL"/exploration_eval.* "$BASE/heldout/"
cp -r "$EVAL/parts" "$EVAL/episodes" "$BASE/heldout/"
python "$BASE/answers.py" "$BASE/heldout" "$BASE/figure3_summary.json" > "$BASE/answers.md"
