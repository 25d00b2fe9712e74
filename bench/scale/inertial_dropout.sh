#!/usr/bin/env bash
# The scale fix of docs/generalization.md E17/E19: the KITTI-sim full-modality recipe again,
# from the same warm-up, with a share P of the training windows' inertial features zeroed
# (train.inertial_dropout=P), for each training seed; then the scale analysis of the new run
# beside the recipe's own full run (the control) on the unseen drives 06 and 09.
#
#   bash bench/scale/inertial_dropout.sh KSIM_WORK OUT P "0 1 2" KITTI_POSES
#
# KSIM_WORK: the --work folder of bench/kitti_sim/make_kitti_sim.py (seed 0) with
# training_seeds.py's seeds under training_seeds/seedN; KITTI_POSES: KITTI's poses/ folder.
set -euo pipefail
work=$1 out=$2 share=$3 seeds=$4 poses=$5
mkdir -p "$out"
for seed in $seeds; do
  if [ "$seed" = 0 ]; then runs=$work/runs; else runs=$work/training_seeds/seed$seed/runs; fi
  run=$out/idrop$share-seed$seed
  if [ -f "$run/last.pt" ]; then
    vsvio train --resume "$run" --no-progress
  else
    vsvio train --preset "$runs/full/config.yaml" --init-from "$runs/warmup/warmup.pt" \
      --set train.inertial_dropout="$share" --out "$run" --no-progress
  fi
  python bench/scale/scale_analysis.py --data "$work/data" --sequences 06,09 \
    --method idrop="$run/last.pt" --method full="$runs/full/last.pt" --modes full,imu-only \
    $(for s in 00 01 02 04 08; do echo --train-poses "$poses/$s.txt"; done) \
    --out "$out/scale-seed$seed.json"
done
