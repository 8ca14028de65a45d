#!/usr/bin/env bash
# Table 2 on CRL-InstructionNav-v1 at the `small` imitation profile: BC for scratch, crl,
# random, random-init and blind, and the random-agent and room-only-oracle controls, 3 seeds each;
# v1's success criterion (1.5 m, `success_protocol="goal"`). The pretrained encoders are the seed-0
# encoders of the `small` pretraining study (baselines/pretrain_small/study/<method>-s0/encoder),
# copied to where `crl-bench run` looks for them, as in ../instruction_small/study.sh. Two
# `crl-bench run` processes (one torch thread each) share OUT: finished cells are skipped, killed
# ones resume, a cell held by the other lane is left to it (a lock per cell).
# Usage: [CODE=DIR] [NICE=N] bash baselines/instruction_v1/study.sh [OUT]   (CODE: a worktree of the
# commit to run; PROFILE=smoke SEEDS=1: the same grid in minutes). The table: OUT/table2_v1.{md,csv,json}.
set -uo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${1:-runs/instruction_v1}; NICE=${NICE:-0}; PROFILE=${PROFILE:-small}; SEEDS=${SEEDS:-3}
CODE=${CODE:-$(cd "$HERE/../.." && pwd)}
mkdir -p "$OUT/pretrain"; OUT=$(realpath "$OUT")
for m in crl random; do
  d="$OUT/pretrain/$m-$PROFILE"
  [ -f "$d/encoder/manifest.json" ] || { mkdir -p "$d"; cp -r "$CODE/baselines/pretrain_small/study/$m-s0/encoder" "$d/"; }
done
runit() {  # LOG METHODS LEARNERS
  local log=$1 t0; t0=$(date +%s); shift
  (cd "$CODE" && OMP_NUM_THREADS=1 PYTHONPATH="$CODE" nice -n "$NICE" python -m crl_bench.cli run --profile "$PROFILE" \
    --seeds "$SEEDS" --out "$OUT" --task instruction_v1 --method $1 --learner $2) >> "$OUT/$log.log" 2>&1
  local rc=$?
  echo "$log ($1 / $2): $(( $(date +%s) - t0 )) s, exit $rc" | tee -a "$OUT/wall.txt"
}
lane1() { runit lane1 "random-agent room-oracle crl random-init" bc; runit lane1 scratch bc; }
lane2() { runit lane2 "random blind" bc; runit lane2 scratch bc; }
lane1 &
lane2 &
wait
(cd "$CODE" && OMP_NUM_THREADS=1 PYTHONPATH="$CODE" python -m crl_bench.cli run --profile "$PROFILE" --seeds "$SEEDS" \
  --out "$OUT" --task instruction_v1 --method "scratch crl random random-init blind room-oracle random-agent" \
  --learner bc) > "$OUT/table2_v1.txt" 2>&1
for ext in md csv json; do cp "$OUT/il_results.$ext" "$OUT/table2_v1.$ext"; done
