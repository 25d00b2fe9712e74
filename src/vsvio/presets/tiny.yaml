# The paper's three-stage structure at CPU size: a small model at a small input size and a
# few epochs per stage, so that it trains on two CPU cores in minutes (simulated data).
preset: tiny
model_preset: tiny
data:
  dataset: kitti
  train_sequences: ["00", "01"]
  val_sequences: ["02"]
  window: 11
  stride: 5
train:
  stages:
    - {name: warmup, epochs: 4, lr: 1.0e-3, selection: "random:0.5", policy_trainable: false}
    - {name: joint, epochs: 3, lr: 3.0e-4, selection: learned, policy_trainable: true}
    - {name: finetune, epochs: 1, lr: 1.0e-5, selection: learned, policy_trainable: true}
  batch_size: 8
  # The paper starts from FlowNet-S; the tiny model starts from the shipped encoder that
  # vsvio pretrained on simulated optical flow (bench/sim_models). From random weights a
  # short tiny run does worse than a constant-motion guess. --from-scratch (or
  # --set train.flownet=null) starts from random weights.
  flownet: sim-tiny-flownet
  # A tiny run has hundreds of joint steps, not the paper's ~56k: the policy gets 100x the
  # stage lr. λ is sized to the pose loss such a run reaches on simulated drives from the
  # flow-pretrained encoder with the gyro prior (~0.0015): at 3e-3 the penalty outweighs the
  # whole pose loss and usage collapses to the first frame (docs/generalization.md, E7).
  optimizer: {betas: [0.9, 0.999], eps: 1.0e-8, weight_decay: 0.0, policy_lr_scale: 100.0}
  loss: {angle_weight: 100.0, usage_weight: 3.0e-4}
  # The paper's 5·exp(-0.05·e) falls to 0.25 over its 60 post-warm-up epochs; a tiny run has
  # 6, so the decay is 10x faster to end as cool. At 0.05 the temperature stayed near 4, and
  # the training-time usage (Gumbel at T≈4) had nothing to do with the inference-time one
  # (Bernoulli of the policy's probability): 10 % against 0.4 %.
  temperature: {initial: 5.0, decay: 0.5}
  grad_clip: 5.0
  amp: "off"
  seed: 0
  val_every: 1
