# The two-arm cell's 3D PIGNN (d = 3, n_u = 12: both arms' spatial twists on the end markers; coiler/models/MODELS.md).
# The network and physics of configs/predictor/default.yaml; the residual is the 3D rod with gravity along -z (the
# dataset's gravity_m_s2) and the tension eliminated — the hanging fiber carries its weight by tension and bending.
# More epochs than the planar default (20, of them 12 data-only warm-up; a pass over the 7 000 training samples of the
# 10 000-sample two-arm dataset). physics_share: see coiler/models/MODELS.md (two-arm cell) for the measured choice.
model:
  history: 2
  hidden: 32
  message_steps: 3
  attention: true
  radius_spacings: 2.5
training:
  seed: 0
  epochs: 20
  scale_epochs: true
  max_epochs: 120
  batch_size: 64
  lr: 1.0e-3
  lr_final: 1.0e-4
  patience: 6
  noise_std_m: 3.0e-4
  val_horizon: 10
  data_fraction: 1.0
  threads: 1
  physics:
    enabled: true
    residual: rollout
    rollout_steps: 3
    tolerance_rho_a_g: 3.0
    transverse_weight: 1.0
    end_margin_nodes: 0
    warmup_epochs: 12
    damping_n_s_m2: 0.0
    v_eps_m_s: 2.0e-3
    strain_ref: 0.01
    axial_weight: 1.0
    eps: 1.0e-8
    physics_share: 0.15
    clamp_tangents: true
    clamp_tolerance_rho_a_g: 6.0
