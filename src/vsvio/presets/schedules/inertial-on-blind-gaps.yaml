# The LSTM reads the inertial feature on the gaps without a frame pair only, the visual one
# on the others (model.inertial_with_vision=false; docs/generalization.md E32-E34). On
# unseen drives the inertial feature beside a visual one pulls a seen gap's speed towards
# the training mean. The recipes train full modality with it from its first step (E33: 6.20
# against 9.77 % on KITTI-sim) and set it on adaptive, random and regular after their
# training with the paper's fusion (E34: IMU only stays intact; the three stay trained alike).
overrides:
  - model.inertial_with_vision=false
