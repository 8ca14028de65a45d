#!/usr/bin/env bash
# Keep a study's finished cells in the repository and rebuild the tables from them: copies each
# finished cell's cell.json, metrics.csv and behaviour.json (behaviour.py's summary of its
# evaluation records) from OUT/cells (runs/ is not kept between machines) into DIR/study/cells,
# then `crl-bench table` writes DIR/il_results.{md,csv,json} from those, cell_times.py
# DIR/cell_times.md (the seconds of each cell), differences.py DIR/differences.md (each method
# minus the others, combined SE) and behaviour.py DIR/behaviour.md (the
# per-episode records, policies and checkpoints stay in OUT). study.sh copies
# baselines/instruction_small/study/cells back into OUT first, so a study cut short resumes where
# the kept cells end.
# The lanes' wall times (OUT/wall.txt) are appended to the kept DEST/wall.txt, each line once.
# A kept cell is never replaced by a different cell.json from OUT (an older or newer evaluation of the
# same cell: OUT may hold a previous pass) unless REPLACE=1.
# Usage: bash baselines/instruction_small/collect.sh [OUT] [DIR]  (DIR: baselines/instruction_small)
set -euo pipefail
OUT=${1:-runs/instruction_small}; DIR=${2:-baselines/instruction_small}; DEST=$DIR/study
HERE=baselines/instruction_small
python $HERE/behaviour.py "$OUT/cells" --write > /dev/null
cells=$(find "$OUT/cells" -name cell.json | sort)
for f in $cells; do  # first check every cell, so that nothing is copied when one is refused
  d=${f%/cell.json}; k="$DEST/${d#"$OUT"/}/cell.json"
  if [ -f "$k" ] && ! cmp -s "$f" "$k" && [ "${REPLACE:-0}" != 1 ]; then
    echo "collect.sh: $f differs from the kept $k (another evaluation of that cell); nothing copied." \
      "Remove the stale one, or run with REPLACE=1 to keep OUT's." >&2
    exit 1
  fi
done
for f in $cells; do
  d=${f%/cell.json}; rel=${d#"$OUT"/}
  mkdir -p "$DEST/$rel"
  cp "$d/cell.json" "$DEST/$rel/"
  for k in metrics.csv behaviour.json; do if [ -f "$d/$k" ]; then cp "$d/$k" "$DEST/$rel/"; fi; done
done
if [ -f "$OUT/wall.txt" ]; then  # append this OUT's lane times to the kept ones (each line once)
  { if [ -f "$DEST/wall.txt" ]; then cat "$DEST/wall.txt"; fi; cat "$OUT/wall.txt"; } | awk '!seen[$0]++' > "$DEST/wall.txt.new"
  mv "$DEST/wall.txt.new" "$DEST/wall.txt"
fi
OMP_NUM_THREADS=1 crl-bench table --runs "$DEST" --out "$DIR"
python $HERE/cell_times.py "$DEST/cells" --out "$DIR/cell_times.md"
python $HERE/behaviour.py "$DEST/cells" --out "$DIR/behaviour.md" > /dev/null
python $HERE/differences.py "$DEST/cells" --out "$DIR/differences.md" > /dev/null
