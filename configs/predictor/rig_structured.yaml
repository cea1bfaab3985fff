# The physics-structured variant on the planar rig as measured in docs/structured.md ("The clamped gripper"):
# default.yaml with the gripper's rotation in the rod step (model.structure.clamp_rotation: the marker next to the held
# one moves with the gripper). `coiler train --data D.h5 --config rig_structured --variants structured`.
# Default PIGNN: the config of the shipped models (coiler/models/MODELS.md). ~30k parameters; trains on CPU in minutes.
# Physics: the rod residual along a 3-step predicted rollout (coiler.predictor.physics_loss.physics_loss_rollout), with a
# model-error allowance of 3 ρAg on the transverse part (the rig's true keypoints leave up to ~1.4 ρAg RMS per node at
# marker resolution, MODELS.md). Epoch counts are passes over the full training split (scale_epochs).
model:
  history: 2
  hidden: 32
  message_steps: 3
  attention: true
  radius_spacings: 2.5
  structure:
    clamp_rotation: true
training:
  seed: 0
  epochs: 16
  scale_epochs: true
  max_epochs: 120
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
    residual: rollout
    rollout_steps: 3
    tolerance_rho_a_g: 3.0
    transverse_weight: 1.0
    end_margin_nodes: 0
    warmup_epochs: 3
    damping_n_s_m2: 0.0
    v_eps_m_s: 2.0e-3
    strain_ref: 0.01
    axial_weight: 1.0
    eps: 1.0e-8
