# The shipped sim-tiny-* models (bench/sim_models/make_models.py): the paper's three-stage
# schedule scaled down to a 2-core CPU. 11-frame windows at stride 10, augmented; warm-up 6
# epochs (lr 1e-3, random 50 %), joint 4 (lr 3e-4), fine-tune 2 (lr 1e-5), batch 8.
overrides:
  - data.augment=true
  - data.stride=10
  - train.stages.warmup.epochs=6
  - train.stages.joint.epochs=4
  - train.stages.finetune.epochs=2
  - train.val_every=4
  # one thread: the LSTM's small ops stall on a second, busy core
  - train.threads=1
