# FlowNet-S pretraining of the tiny preset's visual encoder (64x208, width 0.125) on the
# simulator's exact flow (`vsvio simulate ROOT --flow`), sized for two CPU cores.
preset: tiny
model_preset: tiny
data:
  stride: 1
  val_stride: 1
  augment: {enabled: true, flip_prob: 0.5, brightness: 0.2, colour: 0.1, gamma: 0.2}
train:
  epochs: 20
  # FlowNet's Adam at 1e-4 over ~1M pairs; a CPU run sees a few tens of thousands, so the
  # tiny network starts 10x higher and halves late.
  lr: 1.0e-3
  lr_decay_epochs: [12, 16]
  lr_decay: 0.5
  batch_size: 8
  weight_decay: 4.0e-4
  loss_weights: [0.005, 0.01, 0.02, 0.08, 0.32]
  div_flow: 20.0
  seed: 0
