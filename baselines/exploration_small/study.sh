#!/usr/bin/env bash
# The exploration study at the `small` profile: ROWS x SEEDS pretraining runs, JOBS at a time
# (default 2, one torch thread each), a new run starting as soon as one ends. A row is a name, a
# method and the crl-bench pretrain flags that make it (rows.txt); its runs go to OUT/<row>-s<seed>.
# Each run resumes from its checkpoint if there is one; a finished run is skipped. Wall time per
# run in OUT/wall.txt. CODE=DIR runs the crl_bench of that checkout (a worktree of the commit the
# study is pinned to), default this one.
# Usage: bash baselines/exploration_small/study.sh OUT "random random-stop crl" "0 1 2"
#        QUEUE="crl-k8:0 crl:1" bash baselines/exploration_small/study.sh OUT   (row:seed pairs, in this order)
set -uo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${1:-runs/exploration_small}; ROWS=${2:-"random random-stop crl crl-k8 crl-rollvar"}; SEEDS=${3:-"0 1 2"}
JOBS=${JOBS:-2}; PROFILE=${PROFILE:-small}; NICE=${NICE:-0}; CODE=${CODE:-$(cd "$HERE/../.." && pwd)}
mkdir -p "$OUT"; OUT=$(realpath "$OUT")  # absolute: the runs start in $CODE
export OUT PROFILE NICE CODE HERE
run() {
  local row=$1 s=$2
  local spec; spec=$(awk -v r="$row" '$1 == r {$1 = ""; print}' "$HERE/rows.txt")
  if [ -z "$spec" ]; then echo "no row $row in $HERE/rows.txt" >&2; return 1; fi
  local d="$OUT/$row-s$s"
  if [ -f "$d/encoder/manifest.json" ]; then echo "skip $d"; return; fi
  local t0; t0=$(date +%s)
  # shellcheck disable=SC2086
  (cd "$CODE" && OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} PYTHONPATH="$CODE" nice -n "$NICE" \
    python -m crl_bench.cli pretrain --profile "$PROFILE" --seed "$s" --out "$d" --resume \
    --method $spec) >> "$d.log" 2>&1
  local rc=$?
  echo "$row seed $s: $(( $(date +%s) - t0 )) s, exit $rc" | tee -a "$OUT/wall.txt"
}
export -f run
if [ -n "${QUEUE:-}" ]; then tr ' ' '\n' <<< "$QUEUE" | tr ':' ' '
else for s in $SEEDS; do for r in $ROWS; do echo "$r $s"; done; done; fi | xargs -P "$JOBS" -L 1 bash -c 'run $0 $1'
