# The KITTI-motion benchmark (bench/kitti_sim/make_kitti_sim.py): the shipped models'
# schedule with the tiny preset's own epochs (warm-up 4, joint 3, fine-tune 1). The recipe
# trains the warm-up with it; after the warm-up, kitti-sim-converged.yaml replaces the
# joint and fine-tune epochs (E41, E42).
base: sim-models
overrides:
  - train.stages.warmup.epochs=4
  - train.stages.joint.epochs=3
  - train.stages.finetune.epochs=1
