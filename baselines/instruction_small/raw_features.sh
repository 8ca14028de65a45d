#!/usr/bin/env bash
# Side comparison for the feature standardisation (ILConfig.normalize_features): InstructionNav BC
# for crl and random-init with VLN-CE's raw features (--il.normalize-features False), seed 0 (SEEDS
# to change), against the study's standardised cells of the same seeds. Shares the study's oracle walks
# (--il-walks STUDY_OUT/il_walks; waits on their lock while the study renders them).
# Usage: bash baselines/instruction_small/raw_features.sh [OUT] [STUDY_OUT]; the finished cells
# are kept in baselines/instruction_small/raw_features/study/ and tabulated there (collect.sh).
set -euo pipefail
OUT=${1:-runs/instruction_raw}; STUDY=${2:-runs/instruction_small}; NICE=${NICE:-0}; SEEDS=${SEEDS:-1}
d="$OUT/pretrain/crl-small"
[ -f "$d/encoder/manifest.json" ] || { mkdir -p "$d"; cp -r baselines/pretrain_small/study/crl-s0/encoder "$d/"; }
t0=$(date +%s)
OMP_NUM_THREADS=1 nice -n "$NICE" crl-bench run --profile small --seeds "$SEEDS" --out "$OUT" --il-walks "$STUDY/il_walks" \
  --method crl random-init --task instruction --learner bc --il.normalize-features False > "$OUT/run.log" 2>&1
echo "raw features (crl random-init / instruction / bc): $(( $(date +%s) - t0 )) s" | tee -a "$OUT/wall.txt"
bash baselines/instruction_small/collect.sh "$OUT" baselines/instruction_small/raw_features
