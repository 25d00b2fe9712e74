#!/bin/bash
# Diagnostics beyond the recipe (bench/kitti_sim/README.md, "Beyond the recipe"): each one
# changes one thing of the kept adaptive run (λ 4e-3) or of the full run, trains from the
# recipe's warm-up or from scratch as stated, and scores on 06 and 09 with 10 seeds.
#
#   bash bench/kitti_sim/experiments/run.sh WORK OUT NAME   (from the repository root)
#
# WORK is the recipe's --work folder (renders, frame cache, runs/), OUT a folder for the runs,
# NAME one of: long_joint, no_gyro, window31, window31_5e-3, window31_random,
# window31_regular, full_window31, stride3, full_stride3.
# A finished step is skipped.
set -euo pipefail
WORK=$1 OUT=$2 NAME=$3
RUNS=bench/kitti_sim/runs
WARMUP=$WORK/runs/adaptive-0.0003/warmup.pt  # the recipe's shared warm-up
VSVIO=${VSVIO:-vsvio}
case $NAME in
  long_joint) # joint stage 12 epochs instead of 3, from the shared warm-up
    PRESET=$RUNS/adaptive-0.004/config.yaml SEL=learned
    ARGS=(--init-from "$WARMUP" --set train.stages.joint.epochs=12) ;;
  no_gyro) # rotation regressed from the features, not taken from the gyro: its own warm-up
    PRESET=$RUNS/adaptive-0.004/config.yaml SEL=learned
    ARGS=(--set model.rotation_prior=none) ;;
  window31) # joint and fine-tune on 31-frame windows instead of 11, from the shared warm-up
    PRESET=$RUNS/adaptive-0.004/config.yaml SEL=learned
    ARGS=(--init-from "$WARMUP" --set data.window=31) ;;
  window31_5e-3) # as window31 with λ 5e-3 instead of 4e-3, to land nearer 20 % usage
    PRESET=$RUNS/adaptive-0.004/config.yaml SEL=learned
    ARGS=(--init-from "$WARMUP" --set data.window=31 --set train.loss.usage_weight=0.005) ;;
  window31_random|window31_regular) # the baselines at window31's validation usage (30.7 %)
    KIND=${NAME#window31_}
    SEL=$([ "$KIND" = random ] && echo random:0.3070 || echo regular:3)
    PRESET=$RUNS/$KIND/config.yaml
    ARGS=(--init-from "$WARMUP" --set data.window=31 --set train.stages.joint.selection=$SEL
          --set train.stages.finetune.selection=$SEL) ;;
  full_window31) # full modality on 31-frame windows in every stage, from scratch
    PRESET=$RUNS/full/config.yaml SEL=full ARGS=(--set data.window=31) ;;
  stride3|full_stride3) # control for window31: 11-frame windows at stride 3, so an epoch
    # holds as many frame gaps as window31's (in 3x the windows and optimiser steps)
    if [ "$NAME" = stride3 ]; then
      PRESET=$RUNS/adaptive-0.004/config.yaml SEL=learned
      ARGS=(--init-from "$WARMUP" --set data.stride=3)
    else
      PRESET=$RUNS/full/config.yaml SEL=full ARGS=(--set data.stride=3)
    fi ;;
  *) echo "unknown experiment: $NAME" >&2; exit 2 ;;
esac
RUN=$OUT/$NAME
if [ ! -f "$RUN/done" ]; then
  rm -rf "$RUN"
  # the recipe's config.yaml names its own work folder: point data and cache at WORK
  "$VSVIO" train --preset "$PRESET" --out "$RUN" --no-progress \
    --set data.root="$WORK/data" --set data.cache_dir="$WORK/cache" "${ARGS[@]}"
  touch "$RUN/done"
fi
METHODS=(--method "$NAME=$RUN/last.pt:$SEL")
[ "$NAME" = no_gyro ] && METHODS+=(--method "no_gyro_imu=$RUN/last.pt:imu-only")
[ -f "$RUN/eval/results.json" ] || "$VSVIO" evaluate --data "$WORK/data" --sequences 06,09 \
  --seeds 10 --no-matched --threads 1 --out "$RUN/eval" "${METHODS[@]}"
