#!/usr/bin/env bash
# The env's steps/s under two source trees, side by side in one run: ROUNDS rounds of
# benchmarks/env_speed.py --measure env (one process, torch 1 thread), the trees alternating
# (A B A B ...), so a drift of the machine's speed moves both; medians and the B/A ratio per size.
# Usage: bash benchmarks/env_versions.sh OLD_TREE NEW_TREE [SIZES] [STEPS] [ROUNDS] [TASK]
#   e.g. git worktree add /tmp/before <commit>; bash benchmarks/env_versions.sh /tmp/before . "64 128" 2000 3
set -euo pipefail
A=$(realpath "$1"); B=$(realpath "$2"); SIZES=${3:-"64 128"}; STEPS=${4:-2000}; ROUNDS=${5:-3}; TASK=${6:-explore}
HERE=$(cd "$(dirname "$0")" && pwd); OUT=$(mktemp -d)
for size in $SIZES; do
  for r in $(seq "$ROUNDS"); do
    for tree in A B; do
      src=$A; [ $tree = B ] && src=$B
      PYTHONPATH=$src python "$HERE/env_speed.py" --measure env --task "$TASK" --size "$size" --steps "$STEPS" \
        --json "$OUT/$tree-$size-$r.json" --quiet > /dev/null 2>&1
    done
  done
done
python - "$OUT" "$A" "$B" "$SIZES" "$TASK" <<'PY'
import json, statistics, sys
from pathlib import Path
out, a, b, sizes, task = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4].split(), sys.argv[5]
print(f"task {task}; A = {a}; B = {b}\n")
print("| size | A steps/s (runs) | B steps/s (runs) | B / A (median of per-round ratios) |")
print("|---:|---|---|---:|")
for s in sizes:
    fa = [json.loads(p.read_text())["results"][0]["env"]["fps"] for p in sorted(out.glob(f"A-{s}-*.json"))]
    fb = [json.loads(p.read_text())["results"][0]["env"]["fps"] for p in sorted(out.glob(f"B-{s}-*.json"))]
    ratio = statistics.median(y / x for x, y in zip(fa, fb))
    fmt = lambda v: f"{statistics.median(v):.1f} ({', '.join(f'{x:.0f}' for x in v)})"
    print(f"| {s} | {fmt(fa)} | {fmt(fb)} | {ratio:.2f}x |")
PY
