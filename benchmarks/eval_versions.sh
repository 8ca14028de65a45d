#!/usr/bin/env bash
# The env-bound evaluations' wall times under two source trees, side by side in one run (A B A B
# ...): the oracle's walks of the first WALKS InstructionNav `train` episodes into a fresh walk
# cache (what an imitation cell renders once, 64 px, 500-step limit), the probe data at 64 px
# (crl-bench probe-data, default sets), and the evaluation of a frozen-encoder BC policy's
# episodes (the oracle agent on InstructionNav's 2 x 25 validation episodes, as a stand-in of the
# same env loop). One process, torch 1 thread.
# Usage: bash benchmarks/eval_versions.sh OLD_TREE NEW_TREE [ROUNDS] [WALKS]
set -euo pipefail
A=$(realpath "$1"); B=$(realpath "$2"); ROUNDS=${3:-1}; WALKS=${4:-200}
OUT=$(mktemp -d); export OMP_NUM_THREADS=1
timed() {  # name tree cmd...: wall seconds appended to OUT/times.tsv
  local name=$1 tree=$2; shift 2; local t0; t0=$(date +%s.%N)
  "$@" > "$OUT/last.log" 2>&1 || { cat "$OUT/last.log"; exit 1; }
  echo -e "$name\t$tree\t$(python -c "print(round($(date +%s.%N) - $t0, 1))")" >> "$OUT/times.tsv"
}
for r in $(seq "$ROUNDS"); do
  for tree in A B; do
    src=$A; [ $tree = B ] && src=$B
    rm -rf "$OUT/walks" "$OUT/probe"
    timed "oracle walks ($WALKS InstructionNav train episodes)" $tree env PYTHONPATH="$src" python -c "
from crl_bench.harness.evaluate import make_eval_env
from crl_bench.il.walks import WalkCache
from crl_bench.registry import task_class
make = lambda: make_eval_env('instructionnav', 'train', image_size=64, max_episode_steps=500)
c = WalkCache('$OUT/walks', 'instructionnav', 'train', 64, 500, make, task_class('instructionnav').GOAL_KEY)
c.ensure(list(range($WALKS))); c.close()"
    timed "probe data (64 px)" $tree env PYTHONPATH="$src" python -m crl_bench.cli probe-data --out "$OUT/probe"
    timed "oracle agent, InstructionNav val_seen + val_unseen (2 x 25 episodes)" $tree env PYTHONPATH="$src" python -c "
from crl_bench.harness.evaluate import OracleAgent, evaluate, make_eval_env
for split in ('val_seen', 'val_unseen'):
    env = make_eval_env('instructionnav', split, image_size=64, max_episode_steps=500)
    evaluate(env, OracleAgent(env), range(25), progress=False); env.close()"
  done
done
python - "$OUT/times.tsv" "$A" "$B" <<'PY'
import collections, statistics, sys
rows = collections.defaultdict(lambda: collections.defaultdict(list))
for line in open(sys.argv[1]):
    name, tree, s = line.rstrip("\n").split("\t")
    rows[name][tree].append(float(s))
print(f"A = {sys.argv[2]}; B = {sys.argv[3]}\n")
print("| evaluation | A s | B s | A / B |")
print("|---|---:|---:|---:|")
for name, t in rows.items():
    a, b = statistics.median(t["A"]), statistics.median(t["B"])
    print(f"| {name} | {a:.1f} | {b:.1f} | {a / b:.2f}x |")
PY
