# The paper's recipe (Visual-Selective-VIO, KITTI 00,01,02,04,06,08,09 for training).
# Three stages: a warm-up with random visual selection and the policy frozen, then joint
# training of the policy, then a fine-tune at a tiny learning rate.
preset: paper
model_preset: paper
data:
  dataset: kitti
  train_sequences: ["00", "01", "02", "04", "06", "08", "09"]
  val_sequences: ["05", "07", "10"]
  window: 11
  stride: 10
train:
  stages:
    - {name: warmup, epochs: 40, lr: 5.0e-4, selection: "random:0.5", policy_trainable: false}
    - {name: joint, epochs: 40, lr: 5.0e-5, selection: learned, policy_trainable: true}
    - {name: finetune, epochs: 20, lr: 1.0e-6, selection: learned, policy_trainable: true}
  batch_size: 16
  optimizer: {betas: [0.9, 0.999], eps: 1.0e-8, weight_decay: 0.0, policy_lr_scale: 1.0}
  loss: {angle_weight: 100.0, usage_weight: 3.0e-5}
  temperature: {initial: 5.0, decay: 0.05}
  amp: "off"
  seed: 0
  val_every: 5
