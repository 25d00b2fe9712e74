# `vsvio demo` (the standard scale): the tiny preset's three stages lengthened to fit 16
# short drives in the demo's 15 minutes on 2 CPU cores, with augmentation.
overrides:
  - data.augment=true
  - train.stages.warmup.epochs=8
  - train.stages.joint.epochs=6
  - train.stages.finetune.epochs=2
