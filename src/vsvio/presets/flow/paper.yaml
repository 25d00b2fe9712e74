# FlowNet-S pretraining at the paper's size (512x256 input, width 1), for a GPU. FlowNet-S
# trained with Adam at 1e-4, batch 8, weight decay 4e-4, halving the rate late in training.
preset: paper
model_preset: paper
# The VIO paper preset drops 20 % after every encoder block; FlowNet-S trained without
# dropout. Dropout changes no weight shape, so the encoder still loads into a paper VIO.
model:
  visual_dropout: 0.0
data:
  stride: 1
  val_stride: 1
  augment: {enabled: true, flip_prob: 0.5, brightness: 0.2, colour: 0.1, gamma: 0.2}
  workers: 4
train:
  epochs: 60
  lr: 1.0e-4
  lr_decay_epochs: [30, 40, 50]
  lr_decay: 0.5
  batch_size: 8
  weight_decay: 4.0e-4
  loss_weights: [0.005, 0.01, 0.02, 0.08, 0.32]
  div_flow: 20.0
  seed: 0
