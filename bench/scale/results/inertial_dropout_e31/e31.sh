#!/bin/bash
# E31: the recipe's full-modality stage from each seed's warm-up, with and without inertial
# dropout 0.5, then the scale analysis of both (full, imu-only, no-imu) on 06 and 09.
source /work/main/.venv/bin/activate
export PYTHONPATH=/work/snap1/src
cd /work/snap1
K=/work/exp/ksim; O=/work/exp/e31
mkdir -p $O
for S in 0 1 2; do
  if [ "$S" = 0 ]; then C=bench/kitti_sim/runs; else C=bench/kitti_sim/results/seed$S/runs; fi
  for V in full idrop; do
    R=$O/$V-s$S
    extra=""; [ $V = idrop ] && extra="--set train.inertial_dropout=0.5"
    if [ -f $R/finetune.pt ]; then :; elif [ -f $R/last.pt ]; then python -m vsvio train --resume $R --no-progress;
    else python -m vsvio train --preset $C/full/config.yaml --init-from $K/warmup_s$S/warmup.pt $extra --out $R --no-progress; fi
  done
  [ -f $O/scale-s$S.json ] || python bench/scale/scale_analysis.py --data $K/data --sequences 06,09 \
    --method full=$O/full-s$S/last.pt --method idrop=$O/idrop-s$S/last.pt --modes full,imu-only,no-imu \
    $(for s in 00 01 02 04 08; do echo --train-poses /work/shared/data/kitti/poses/$s.txt; done) \
    --out $O/scale-s$S.json
done
echo E31 DONE
