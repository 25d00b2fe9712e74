# The KITTI-motion benchmark (bench/kitti_sim/make_kitti_sim.py): the shipped models'
# schedule with the tiny preset's own epochs (warm-up 4, joint 3, fine-tune 1); measured
# under this machine's load, 6/4/2 would not fit the ~100 minutes.
base: sim-models
overrides:
  - train.stages.warmup.epochs=4
  - train.stages.joint.epochs=3
  - train.stages.finetune.epochs=1
