# A tiny diffusion model for the CLI tests: seconds to train, not meant to be good.
# `model.horizon` and `model.max_objects` are taken from the dataset.
model:
  state_dim: 8
  horizon: 64
  base_channels: 8
  channel_mults: [4, 4]
  kernel_size: 3
  norm_groups: 4
  attention_heads: 2
  attention_head_dim: 4
  context_dim: 8
  language_dim: 384
  max_objects: 1
diffusion:
  steps: 20
  schedule: { kind: exponential, beta_start: 0.0001, beta_end: 1.0 }
  ddim_steps: 4
train:
  batch_size: 32
  learning_rate: 0.001
  lr_schedule: { kind: constant }
  epochs: 1
  validation_fraction: 0.1
  patience: 5
  description_probability: 0.2
  grad_clip: 1.0
  seed: 0
