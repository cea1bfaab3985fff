# A tiny, fast model for tests and smoke runs (not for use in the loop).
model:
  history: 2
  hidden: 16
  message_steps: 1
  attention: true
  radius_spacings: 2.5
training:
  seed: 0
  epochs: 2
  batch_size: 32
  lr: 2.0e-3
  lr_final: 1.0e-3
  patience: 2
  noise_std_m: 3.0e-4
  val_horizon: 3
  physics:
    enabled: true
    warmup_epochs: 0
