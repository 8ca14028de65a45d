#!/usr/bin/env bash
# The leaderboard's baseline rows: encoders of the `small` studies, each submitted as any user's
# encoder is, marked --baseline, one after the other. An entry is METHOD[:SEED] (seed 0 when left
# out): random-init is a random-init small_cnn (initialisation seed SEED, as the probes' random-init
# rows); METHOD.onnx is METHOD's encoder exported as one ONNX file (crl-bench export-onnx); any
# other is baselines/pretrain_small/study/METHOD-sSEED/encoder, else
# baselines/exploration_small/study/METHOD-sSEED/encoder. A name already on the board (same
# weights and suite) is skipped. Wall time per submission in baselines/leaderboard/wall.txt; the
# page in leaderboard/page/.
# Usage: bash baselines/leaderboard/submit_baselines.sh ["crl random-init random counts rnd atc pointnav random-stop crl:1"]
# NICE=N runs each at that nice level; JOBS=N is submit's --jobs (0: one per CPU core).
set -euo pipefail
NAMES=${1:-"crl random-init random counts rnd atc pointnav random-stop crl-rollvar crl-k8"}
DB=${DB:-leaderboard/leaderboard.sqlite}; SUITE=${SUITE:-small}; NICE=${NICE:-0}; JOBS=${JOBS:-0}
HERE=baselines/leaderboard
for entry in $NAMES; do
  m=${entry%%:*}; s=0; [ "$entry" != "$m" ] && s=${entry#*:}
  base=${m%.onnx}
  if [ "$base" = random-init ]; then
    dir=$HERE/random-init-s$s
    [ -f "$dir/manifest.json" ] || python -c "
import sys
from crl_bench.checkpoint import save_encoder
from crl_bench.probes.run import random_init_encoder
save_encoder(sys.argv[1], random_init_encoder('small_cnn', 64, int(sys.argv[2])), {'method': 'random-init', 'config': {'seed': int(sys.argv[2])}})
" "$dir" "$s"
  elif [ -d baselines/pretrain_small/study/$base-s$s/encoder ]; then
    dir=baselines/pretrain_small/study/$base-s$s/encoder
  else
    dir=baselines/exploration_small/study/$base-s$s/encoder
  fi
  name="$base (small, seed $s)"
  if [ "$m" != "$base" ]; then  # the ONNX export of that encoder
    mkdir -p "$HERE/onnx"; onnx_file=$HERE/onnx/$base-s$s.onnx
    python -m crl_bench.cli export-onnx --encoder "$dir" --out "$onnx_file"
    dir=$onnx_file; name="$base (small, seed $s, ONNX)"
  fi
  if python -c "
import sys
from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import get_suite
from crl_bench.leaderboard.validate import check
sha = check(sys.argv[1]).sha256
sys.exit(0 if any(r['name'] == sys.argv[2] and r['sha256'] == sha for r in store.rows(sys.argv[3], get_suite(sys.argv[4]).version)) else 1)
" "$dir" "$name" "$DB" "$SUITE"; then echo "skip $name: on the board"; continue; fi
  t0=$(date +%s)
  nice -n "$NICE" python leaderboard/submit.py submit "$dir" --name "$name" --baseline --suite "$SUITE" --db "$DB" --jobs "$JOBS"
  echo "$name: $(( $(date +%s) - t0 )) s ($(git describe --always --dirty))" | tee -a $HERE/wall.txt
done
python leaderboard/submit.py page --suite "$SUITE" --db "$DB" --out leaderboard/page
