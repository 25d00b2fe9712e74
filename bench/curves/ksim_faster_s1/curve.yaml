preset: tiny
model_preset: tiny
model:
  image_size:
  - 64
  - 208
  visual_width: 0.125
  visual_dropout: 0.0
  v_dim: 64
  imu_channels:
  - 16
  - 32
  - 64
  imu_dropout: 0.0
  i_dim: 32
  fusion: cat
  lstm_hidden: 96
  lstm_layers: 2
  lstm_dropout: 0.0
  regressor_hidden: 64
  policy_hidden:
  - 64
  - 16
  policy_norm: layer
  policy_standardize: true
  policy_detach_inertial: true
  policy_correction: false
  rotation_prior: gyro
  rotation_residual_scale: 0.01
  rotation_residual_full_gradient: false
  inertial_with_vision: false
data:
  dataset: kitti
  root: /work/exp/e47/s1/data
  imu_frame: imu
  train_sequences:
  - '00'
  - '01'
  - '02'
  - '04'
  - '08'
  - '10'
  - '11'
  - '12'
  - '13'
  val_sequences:
  - '06'
  - '09'
  window: 21
  stride: 1
  cache_dir: /work/exp/e47/s1/cache
  augment: true
  sample_weights: false
  workers: 0
train:
  stages:
  - name: warmup
    epochs: 4
    lr: 0.001
    selection: random:0.5
    policy_trainable: false
  - name: joint
    selection: full
    policy_trainable: false
    epochs: 2
    lr: 0.0003
  batch_size: 8
  optimizer:
    betas:
    - 0.9
    - 0.999
    eps: 1.0e-08
    weight_decay: 0.0
    policy_lr_scale: 100.0
  loss:
    angle_weight: 100.0
    usage_weight: 0.0003
    segment_weight: 0.0
    policy_target: gain
    target_usage: 0.2
    policy_weight: 1.0
    teacher_horizon: 1
    teacher_decisions: fire
    branches: taken
  temperature:
    initial: 5.0
    decay: 0.5
  selection_override: null
  grad_clip: 5.0
  burn_in: 10
  amp: 'off'
  compile: false
  channels_last: false
  inertial_dropout: 0.0
  ema_decay: 0.9995
  ema_start: 5
  init: torch
  seed: 1
  deterministic: true
  device: cpu
  threads: 1
  flownet: sim-tiny-flownet
  max_steps_per_epoch: null
  val_every: 1
  keep_every: 1
  val_selection: null
  val_seed: 0
  log_every: 10
