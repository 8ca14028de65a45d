#!/usr/bin/env bash
# The paper's Table 2 at the `small` imitation profile, plus BC rows for ObjectNav and
# ImageNav, 3 seeds each (scratch: its encoder trained end to end by the imitation loss). The
# pretrained encoders are the seed-0 encoders of the `small` pretraining study
# (baselines/pretrain_small/study/<method>-s0/encoder), copied to where `crl-bench run` looks for
# them (OUT/pretrain/<method>-small/encoder), so nothing is pretrained here. Two `crl-bench run`
# processes at a time (one torch thread each) share OUT: cells are skipped when finished, resumed
# when killed, and left for later while the other process holds them (a lock per cell); the oracle
# walks' cache (OUT/il_walks) is rendered once, under a lock. A last `crl-bench run` over every
# method reads the finished cells back and writes each table (OUT/table2_*.{md,csv,json}).
# Usage: bash baselines/instruction_small/study.sh [OUT]; then collect.sh [OUT] keeps the finished cells.
# NICE=N: each at that nice level; PROFILE=smoke SEEDS=1: the same grid in minutes (a check of the script).
set -uo pipefail
OUT=${1:-runs/instruction_small}; NICE=${NICE:-0}; PROFILE=${PROFILE:-small}; SEEDS=${SEEDS:-3}
mkdir -p "$OUT/pretrain"
# the finished cells kept in the repository (collect.sh) are not run again
[ -d baselines/instruction_small/study/cells ] && cp -rn baselines/instruction_small/study/cells "$OUT/"
for m in crl random rnd atc; do
  d="$OUT/pretrain/$m-$PROFILE"
  [ -f "$d/encoder/manifest.json" ] || { mkdir -p "$d"; cp -r "baselines/pretrain_small/study/$m-s0/encoder" "$d/"; }
done
runit() {  # LOG METHODS TASKS LEARNERS
  local log=$1 t0; t0=$(date +%s); shift
  OMP_NUM_THREADS=1 nice -n "$NICE" crl-bench run --profile "$PROFILE" --seeds "$SEEDS" --out "$OUT" \
    --method $1 --task $2 --learner $3 >> "$OUT/$log.log" 2>&1
  local rc=$?
  echo "$log ($1 / $2 / $3): $(( $(date +%s) - t0 )) s, exit $rc" | tee -a "$OUT/wall.txt"
}
# Two lanes, each in order: Table 2's cheaper BC rows (instruction following), the BC rows of
# ObjectNav (lane 1) or ImageNav (lane 2), the frozen encoders' DAgger rows, then scratch (its
# encoder trained from pixels: the slowest cells). The walk caches are built by the first cell to
# need them.
lane1() {
  runit lane1 "random-agent crl blind atc" instruction bc
  runit lane1 "crl random random-init" objectnav bc
  runit lane1 "crl random atc" instruction dagger
  runit lane1 scratch instruction bc
  runit lane1 scratch instruction dagger
}
lane2() {
  runit lane2 "random-init random rnd" instruction bc
  runit lane2 "crl random random-init" imagenav bc
  runit lane2 "random-init rnd blind" instruction dagger
  runit lane2 scratch instruction dagger  # with lane 1: each cell is locked, so the lanes share scratch's seeds
}
runit controls random-agent "objectnav imagenav" bc   # the uniform random agent on ObjectNav and ImageNav (evaluation only, ~1 min)
lane1 &
lane2 &
wait
# the tables, from the finished cells (each call writes OUT/il_results.*: kept under its own name)
table() {  # NAME TASKS METHODS LEARNERS
  OMP_NUM_THREADS=1 crl-bench run --profile "$PROFILE" --seeds "$SEEDS" --out "$OUT" --task $2 --method $3 --learner $4 \
    > "$OUT/$1.txt" 2>&1
  for ext in md csv json; do cp "$OUT/il_results.$ext" "$OUT/$1.$ext"; done
}
table table2_instruction instruction "scratch crl random rnd atc random-init blind random-agent" "bc dagger"
table table2_bc_objectnav_imagenav "objectnav imagenav" "crl random random-init random-agent" bc
