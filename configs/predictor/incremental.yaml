# PIGNN with the one-step incremental rod residual (the config of the models shipped before the rollout residual; compare with default.yaml).
model:
  history: 2
  hidden: 32
  message_steps: 3
  attention: true
  radius_spacings: 2.5
training:
  seed: 0
  epochs: 14
  batch_size: 64
  lr: 1.0e-3
  lr_final: 1.0e-4
  patience: 4
  noise_std_m: 3.0e-4
  val_horizon: 10
  data_fraction: 1.0
  threads: 1
  physics:
    enabled: true
    residual: incremental
    tolerance_rho_a_g: 0.0
    warmup_epochs: 3
    damping_n_s_m2: 0.0
    v_eps_m_s: 2.0e-3
    strain_ref: 0.01
    axial_weight: 1.0
    eps: 1.0e-8
