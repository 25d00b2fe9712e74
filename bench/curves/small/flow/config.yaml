preset: tiny
model_preset: tiny
model:
  image_size:
  - 64
  - 208
  visual_width: 0.25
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
  policy_standardize: false
  policy_detach_inertial: false
  policy_correction: false
  rotation_prior: gyro
  rotation_residual_scale: 0.01
  rotation_residual_full_gradient: false
data:
  root: /work/main/sim_models_work/train_flow
  train_sequences:
  - '00'
  - '01'
  - '02'
  - '03'
  - '04'
  - '05'
  - '06'
  - '07'
  - '08'
  - '09'
  - '10'
  - '11'
  - '12'
  - '13'
  - '14'
  - '15'
  - '16'
  - '17'
  - '18'
  - '19'
  - '20'
  - '21'
  - '22'
  - '23'
  - '24'
  - '25'
  - '26'
  - '27'
  - '28'
  - '29'
  - '30'
  - '31'
  - '32'
  - '33'
  - '34'
  - '35'
  - '36'
  - '37'
  - '38'
  - '39'
  val_root: /work/main/sim_models_work/flow_val
  val_sequences:
  - '00'
  - '01'
  stride: 2
  val_stride: 1
  cache_dir: /work/exp/small/flowcache
  augment:
    enabled: true
    flip_prob: 0.5
    brightness: 0.2
    colour: 0.1
    gamma: 0.2
  workers: 0
train:
  epochs: 12
  lr: 0.001
  lr_decay_epochs:
  - 8
  - 10
  lr_decay: 0.5
  batch_size: 8
  betas:
  - 0.9
  - 0.999
  weight_decay: 0.0004
  loss_weights:
  - 0.005
  - 0.01
  - 0.02
  - 0.08
  - 0.32
  div_flow: 20.0
  grad_clip: null
  outlier_px: 3.0
  seed: 0
  deterministic: true
  device: cpu
  threads: 1
  max_steps_per_epoch: null
  val_every: 1
  val_batch_size: 16
  log_every: 10
