#!/usr/bin/env bash
# The exploration study at the `small` profile: METHODS x SEEDS pretraining runs,
# JOBS at a time (default 2, one torch thread each: the learner holds one core, its env workers
# mostly wait), a new run starting as soon as one ends. Each run resumes from its checkpoint if
# it exists; a finished run is skipped. Wall time per run (this invocation) in OUT/wall.txt.
# Usage: bash baselines/pretrain_small/study.sh OUT "crl random" "0 1 2" [crl-bench pretrain flags, e.g. --set min_steps_per_house=0]
# PROFILE=medium runs the `medium` profile (default small); NICE=N runs each at that nice level.
set -uo pipefail
OUT=${1:-runs/pretrain_study}; METHODS=${2:-"crl random"}; SEEDS=${3:-"0 1 2"}; shift 3 || true
JOBS=${JOBS:-2}; PROFILE=${PROFILE:-small}; NICE=${NICE:-0}
mkdir -p "$OUT"
EXTRA="$*"  # the crl-bench flags (no spaces inside one flag)
export OUT EXTRA PROFILE NICE
run() {
  local m=$1 s=$2; shift 2
  local d="$OUT/$m-s$s"
  if [ -f "$d/encoder/manifest.json" ]; then echo "skip $d"; return; fi
  local t0; t0=$(date +%s)
  OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} nice -n "$NICE" crl-bench pretrain --method "$m" --profile "$PROFILE" --seed "$s" \
    --out "$d" --resume "$@" >> "$d.log" 2>&1
  local rc=$?
  echo "$m seed $s: $(( $(date +%s) - t0 )) s, exit $rc" | tee -a "$OUT/wall.txt"
}
export -f run
for s in $SEEDS; do for m in $METHODS; do echo "$m $s"; done; done |
  xargs -P "$JOBS" -L 1 bash -c 'run $0 $1 $EXTRA'
