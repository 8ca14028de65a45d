#!/usr/bin/env bash
# Side comparison for the feature standardisation (ILConfig.normalize_features): InstructionNav BC
# for crl and random-init with VLN-CE's raw features (--il.normalize-features False), seed 0 (SEEDS
# to change), against the study's standardised cells of the same seeds. Shares the study's oracle walks
# (--il-walks STUDY_OUT/il_walks; waits on their lock while the study renders them).
# Usage: bash baselines/instruction_small/raw_features.sh [OUT] [STUDY_OUT]; the finished cells
# are kept in baselines/instruction_small/raw_features/ and tabulated there.
set -euo pipefail
OUT=${1:-runs/instruction_raw}; STUDY=${2:-runs/instruction_small}; NICE=${NICE:-0}; SEEDS=${SEEDS:-1}
for m in crl; do
  d="$OUT/pretrain/$m-small"
  [ -f "$d/encoder/manifest.json" ] || { mkdir -p "$d"; cp -r "baselines/pretrain_small/study/$m-s0/encoder" "$d/"; }
done
t0=$(date +%s)
OMP_NUM_THREADS=1 nice -n "$NICE" crl-bench run --profile small --seeds "$SEEDS" --out "$OUT" --il-walks "$STUDY/il_walks" \
  --method crl random-init --task instruction --learner bc --il.normalize-features False > "$OUT/run.log" 2>&1
echo "raw features (crl random-init / instruction / bc): $(( $(date +%s) - t0 )) s" | tee -a "$OUT/wall.txt"
DEST=baselines/instruction_small/raw_features
python baselines/instruction_small/behaviour.py "$OUT/cells" --write > /dev/null
find "$OUT/cells" -name cell.json | while read -r f; do
  d=${f%/cell.json}; rel=${d#"$OUT"/}; mkdir -p "$DEST/$rel"; cp "$d/cell.json" "$DEST/$rel/"
  for k in metrics.csv behaviour.json; do if [ -f "$d/$k" ]; then cp "$d/$k" "$DEST/$rel/"; fi; done
done
cp "$OUT/wall.txt" "$DEST/"
OMP_NUM_THREADS=1 crl-bench table --runs "$DEST" --out "$DEST"
