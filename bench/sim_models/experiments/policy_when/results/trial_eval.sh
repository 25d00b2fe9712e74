#!/bin/bash
cd /work/main
R=/work/exp/pw/runs
for s in 0 1 2; do
  F=$R/teach-fire-l0-s$s/last.pt
  env PYTHONPATH=/work/wt21/src .venv/bin/python -m vsvio evaluate --data /work/exp/trial_worlds --sequences 00,01,02 --seeds 10 --threads 1 --no-matched --no-plots \
    --method adaptive=$F:learned:fire --method random=$F:random:0.2 --method regular=$F:regular:5 \
    --method random_alike=$R/random-burn-random0.2-s$s/last.pt:random:0.2 \
    --method regular_alike=$R/regular-burn-regular5-s$s/last.pt:regular:5 \
    --out /work/exp/trial_eval_s$s
done
