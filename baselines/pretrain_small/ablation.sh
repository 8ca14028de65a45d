#!/usr/bin/env bash
# The short ablation of the exploration study: crl at the `small` profile for 15,360 frames (60
# updates), 2 seeds, each of the study's choices reverted one at a time, plus the shuffled-reward
# control. The reference (the defaults) is the first 60 updates of the study's crl runs of seeds 0
# and 1 (study.sh): nothing in a run depends on its frame budget, so a 15,360-frame run is the first 60 updates of a longer one. Usage: bash baselines/pretrain_small/ablation.sh [OUT]   (default runs/pretrain_ablation)
set -uo pipefail
OUT=${1:-runs/pretrain_ablation}
HERE=$(dirname "$0")
declare -A SETS=(
  [new_house_every_episode]="min_steps_per_house=0"
  [stop_is_noop]="stop_ends_episode=false"
  [batches_with_replacement]="rep_sampling=replacement"
  [advantages_normalised]="normalize_advantages=true"
  [authors_reward_norm]="reward_norm_stat=rollout_return_var"
  [shuffled_reward]="reward_shuffle=true"
)
for name in new_house_every_episode stop_is_noop batches_with_replacement advantages_normalised \
            authors_reward_norm shuffled_reward; do
  if [ -n "${SETS[$name]}" ]; then extra=(--set ${SETS[$name]}); else extra=(); fi
  bash "$HERE/study.sh" "$OUT/$name" crl "0 1" --total-frames 15360 "${extra[@]}"
done
