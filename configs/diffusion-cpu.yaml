# The model trained for the CPU report (see the README): the paper's U-Net with the two
# deepest levels capped at 128 channels (2.4× fewer FLOPs per step), the cosine noise
# schedule, and the fast warm-up + cosine learning rate. Use with a time budget:
#   drom train --config configs/diffusion-cpu.yaml --time-budget 25m
model:
  state_dim: 8
  horizon: 64
  base_channels: 32
  channel_mults: [1, 2, 4, 4]
  kernel_size: 5
  norm_groups: 8
  attention_heads: 4
  attention_head_dim: 16
  context_dim: 64
  language_dim: 384
  max_objects: 1
diffusion:
  steps: 100
  schedule: { kind: cosine, s: 0.008 }
  ddim_steps: 25
train:
  batch_size: 32
  learning_rate: 0.001
  lr_schedule: { kind: warmup_cosine, warmup_steps: 200, min_factor: 0.05 }
  epochs: 1000
  validation_fraction: 0.05
  patience: 1000
  description_probability: 0.2
  grad_clip: 1.0
  seed: 0
