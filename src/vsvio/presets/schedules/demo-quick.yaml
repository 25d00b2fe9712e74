# `vsvio demo --quick`: one short epoch per stage, only to show that the recipe runs.
overrides:
  - data.augment=true
  - train.stages.warmup.epochs=1
  - train.stages.joint.epochs=1
  - train.stages.finetune.epochs=1
  - train.max_steps_per_epoch=6
