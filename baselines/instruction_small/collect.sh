#!/usr/bin/env bash
# Keep a study's finished cells in the repository and rebuild the tables from them: copies each
# finished cell's cell.json, metrics.csv and behaviour.json (behaviour.py's summary of its
# evaluation records) from OUT/cells (runs/ is not kept between machines)
# into baselines/instruction_small/study/cells, then `crl-bench table` writes
# baselines/instruction_small/il_results.{md,csv,json} from those and cell_times.md (the
# seconds of each cell; the per-episode records,
# policies and checkpoints stay in OUT). study.sh copies them back into OUT first, so a study
# cut short resumes where the kept cells end.
# Usage: bash baselines/instruction_small/collect.sh [OUT]
set -euo pipefail
OUT=${1:-runs/instruction_small}; DEST=baselines/instruction_small/study
python baselines/instruction_small/behaviour.py "$OUT/cells" --write > /dev/null
find "$OUT/cells" -name cell.json | sort | while read -r f; do
  d=${f%/cell.json}; rel=${d#"$OUT"/}
  mkdir -p "$DEST/$rel"
  cp "$d/cell.json" "$DEST/$rel/"
  for k in metrics.csv behaviour.json; do if [ -f "$d/$k" ]; then cp "$d/$k" "$DEST/$rel/"; fi; done
done
[ -f "$OUT/wall.txt" ] && cp "$OUT/wall.txt" "$DEST/wall.txt"
OMP_NUM_THREADS=1 crl-bench table --runs "$DEST" --out baselines/instruction_small
python baselines/instruction_small/cell_times.py "$DEST/cells" --out baselines/instruction_small/cell_times.md
python baselines/instruction_small/behaviour.py "$DEST/cells" --out baselines/instruction_small/behaviour.md > /dev/null
