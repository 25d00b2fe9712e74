# The KITTI-motion benchmark after its warm-up, at the budget its learning curves converged
# at (docs/generalization.md E36, E41): a window at every frame, one joint stage at lr 3e-4
# with a weight average from the first joint step on, no fine-tune. Three epochs of the
# training drives and their 1.5-times-faster renders (make_kitti_sim.py's FAST) are 7,590
# steps of batch 8, E36's 7,272 without them; after that the unseen drives' t_rel is flat
# or rising while the training loss falls. Given to every variant after the shared warm-up,
# so that all four stay trained alike.
overrides:
  - data.stride=1
  - train.stages.joint.epochs=3
  - train.stages.finetune.epochs=0
  - train.ema_decay=0.9995
  # epochs of the whole run before the average starts: the warm-up's 4 and the first joint
  # epoch, as E36's curves (the average copies the weights until then)
  - train.ema_start=5
  - train.val_every=1
