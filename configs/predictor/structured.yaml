# The physics-structured variant on the planar rig (`coiler train --variants structured --config structured`): the
# default network as the residual of the identified rod step (coiler.predictor.structured), trained on its own 4-step
# rollouts (data_rollout_steps): a one-step loss made the residual worse than none at 10 steps on the rig
# (docs/structured.md). Otherwise default.yaml.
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
    clamp_rotation: true  # the gripper's rotation moves the held marker's neighbour (measured: docs/structured.md)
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
  data_rollout_steps: 4
  physics:
    enabled: false
