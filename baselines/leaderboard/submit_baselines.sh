#!/usr/bin/env bash
# The leaderboard's baseline rows (issue 16): the seed-0 encoders of the `small` pretraining study
# (baselines/pretrain_small/study/<method>-s0/encoder) and a random-init encoder (initialisation
# seed 0, as the probes' random-init row), each submitted as any user's encoder is, marked
# --baseline, one after the other. A name already on the board (same weights and suite) is skipped.
# Wall time per submission in baselines/leaderboard/wall.txt; the page in leaderboard/page/.
# Usage: bash baselines/leaderboard/submit_baselines.sh ["crl random-init random counts rnd atc pointnav"]
# NICE=N runs each at that nice level.
set -euo pipefail
NAMES=${1:-"crl random-init random counts rnd atc pointnav"}
DB=${DB:-leaderboard/leaderboard.sqlite}; SUITE=${SUITE:-small}; NICE=${NICE:-0}
HERE=baselines/leaderboard
for m in $NAMES; do
  if [ "$m" = random-init ]; then
    dir=$HERE/random-init-s0
    [ -f "$dir/manifest.json" ] || python -c "
import sys
from crl_bench.checkpoint import save_encoder
from crl_bench.probes.run import random_init_encoder
save_encoder(sys.argv[1], random_init_encoder('small_cnn', 64, 0), {'method': 'random-init', 'config': {'seed': 0}})
" "$dir"
  else
    dir=baselines/pretrain_small/study/$m-s0/encoder
  fi
  name="$m (small, seed 0)"
  if python -c "
import sys
from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import get_suite
from crl_bench.leaderboard.validate import check
sha = check(sys.argv[1]).sha256
sys.exit(0 if any(r['name'] == sys.argv[2] and r['sha256'] == sha for r in store.rows(sys.argv[3], get_suite(sys.argv[4]).version)) else 1)
" "$dir" "$name" "$DB" "$SUITE"; then echo "skip $name: on the board"; continue; fi
  t0=$(date +%s)
  nice -n "$NICE" python leaderboard/submit.py submit "$dir" --name "$name" --baseline --suite "$SUITE" --db "$DB"
  echo "$name: $(( $(date +%s) - t0 )) s ($(git describe --always --dirty))" | tee -a $HERE/wall.txt
done
python leaderboard/submit.py page --suite "$SUITE" --db "$DB" --out leaderboard/page
