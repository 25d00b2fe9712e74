#!/bin/bash
# P8 on the trial worlds (P6's: vsvio simulate TRIAL --count 3 --frames 600 --seed 7117
# --resolution 64x208): teach-fire-both against regular skipping trained alike on one branch
# (P4) and on both (regular-both), 10 evaluation seeds. Usage: trial_eval_p8.sh RUNS TRIAL OUT
set -euo pipefail
R=${1:-/work/exp/pw/runs}; TRIAL=${2:-/work/exp/trial_worlds}; OUT=${3:-/work/exp}
for s in 0 1 2; do
  F=$R/teach-fire-both-l0-s$s/last.pt
  vsvio evaluate --data "$TRIAL" --sequences 00,01,02 --seeds 10 --threads 1 --no-matched --no-plots \
    --method adaptive=$F:learned:fire --method regular=$F:regular:5 \
    --method regular_both=$R/regular-both-regular5-s$s/last.pt:regular:5 \
    --method regular_alike=$R/regular-burn-regular5-s$s/last.pt:regular:5 \
    --out "$OUT/trial_eval_p8_s$s"
done
