# Real recordings (coiler import; DEFORM-style: both ends driven, 3D, irregular spacing) at the loop's 10 Hz. Differs from
# default.yaml in what long recorded rollouts need: Loss_d over the network's own 8-step rollout (data_rollout_steps)
# and the best epoch by deform_l1_cm over the val split's whole recordings (val_metric: deform); every driven marker
# joined to every keypoint (control_edges_all: a held cable's shape follows its ends). Sized to train in < 10 min on
# a loaded 2-core machine (MODELS.md). Physics: the
# non-uniform rod residual along a 3-step predicted rollout (gravity cancels in that form), allowance 1 ρAg.
model:
  history: 2
  hidden: 32
  message_steps: 3
  attention: true
  radius_spacings: 2.5
  control_edges_all: true
  linear_prior: true
training:
  seed: 0
  epochs: 18
  scale_epochs: true
  max_epochs: 300
  batch_size: 64
  lr: 2.0e-3
  lr_final: 1.0e-4
  patience: 18
  noise_std_m: 3.0e-4
  val_horizon: 10
  data_fraction: 1.0
  threads: 1
  data_rollout_steps: 8
  val_metric: deform
  physics:
    enabled: true
    residual: rollout
    rollout_steps: 3
    tolerance_rho_a_g: 1.0
    transverse_weight: 1.0
    end_margin_nodes: 0
    warmup_epochs: 4
    damping_n_s_m2: 0.0
    v_eps_m_s: 2.0e-3
    strain_ref: 0.01
    axial_weight: 1.0
    eps: 1.0e-8
