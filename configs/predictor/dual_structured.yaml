# The physics-structured variant on the two-arm cell (`coiler train --variants structured --config dual_structured`): the
# identified 3D rod step (coiler.predictor.structured: bending, stretch, damping, gravity, both clamps following their
# tools' twists including the rotation, clamp_rotation) plus the dual network (configs/predictor/dual.yaml) as its
# residual, trained on its own 4-step rollouts (data_rollout_steps, as configs/predictor/structured.yaml: a one-step loss
# made the residual worse than none at 10 steps on the planar rig, docs/structured.md). No physics loss: the rod is the
# physics. Schedule: dual.yaml's epochs and patience.
model:
  history: 2
  hidden: 32
  message_steps: 3
  attention: true
  radius_spacings: 2.5
  structure:
    fit: fit_then_joint
    fit_iterations: 60
    fit_windows: 512
    fit_rollout_steps: 3
    theta_lr: 1.0e-2
    implicitness: 1.0
    clamp_rotation: true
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
  data_rollout_steps: 4
  physics:
    enabled: false
