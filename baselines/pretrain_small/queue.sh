#!/usr/bin/env bash
# The rest of the Figure 3 study after the pointnav fix, as run on 2026-12-16: an explicit queue, 2 at a time
# (study.sh's run(): a finished run is skipped, an unfinished one resumes). Next: counts/atc seeds 1, 2.
cd "$(dirname "$0")/../.."
source <(sed -n '/^run() {/,/^}/p' baselines/pretrain_small/study.sh)
export OUT=runs/pretrain_study EXTRA=""
export -f run
printf '%s\n' "pointnav 0" "rnd 1" "pointnav 1" "rnd 2" "pointnav 2" "counts 1" "atc 1" "counts 2" "atc 2" |
  xargs -P 2 -L 1 bash -c 'run $0 $1 $EXTRA'
