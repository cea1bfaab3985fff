"""The two-arm cell's keypoint sensor, built for a `DualArmRig`: its cameras calibrated in the rig, the fiber's spacing.

`make_dual_sensor(rig)` is the one call the loop makes: every camera of the rig's camera set is calibrated (intrinsics
and pose) from ChArUco board images rendered in the cleared cell (`coiler.rig_calibration.ensure_dual_calibration`,
cached by config hash in ``$COILER_CACHE``), and a `perception.multiview.MultiViewMarkerSensor` (a
`coiler.core.interfaces.KeypointSensor` of several views) is made for the rig's fiber. Per tick:
``sensor.step(rig.capture_views(), gripper_positions_m(rig))`` → `Keypoints` (N, 3) ordered from arm 0's gripper to
arm 1's. The grippers' positions come from the joint states and the arms' forward kinematics, never from the fiber.

Named after its cell: it builds the two-view 3D sensor, whose cameras are calibrated in the two-arm rig itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coiler.core.errors import ConfigError
from coiler.rig_calibration import ensure_dual_calibration
from perception.multiview_config import MultiViewConfig, load_multiview_config


def gripper_positions_m(rig) -> np.ndarray:
    """(2, 3) both TCP positions (table frame, m) from the rig's joint states and each arm's forward kinematics."""
    return np.stack([arm.tcp_transform(s.positions_rad)[:3, 3] for arm, s in zip(rig.arms, rig.joint_states())])


def check_camera_set(rig, cameras) -> None:
    """One-line `ConfigError` unless ``cameras`` (a `CameraSetConfig`) is exactly the camera set the rig renders."""
    if list(cameras.cameras) != list(rig.camera_names):
        raise ConfigError(f"camera set {list(cameras.cameras)} does not match the rig's cameras {list(rig.camera_names)} (names and order)")
    for name, cam in cameras.cameras.items():
        if cam != rig.camera_set.cameras[name]:
            raise ConfigError(f"camera set: camera '{name}' differs from the one the rig renders (configs/cameras_dual.yaml)")


def make_dual_sensor(rig, perception=None, cameras=None, cache_root: Path | None = None):
    """A calibrated `MultiViewMarkerSensor` for ``rig`` (a `DualArmRig`) and its fiber.

    perception: a `MultiViewConfig`, a YAML path or None (configs/perception_dual.yaml); its marker count is the fiber's.
    cameras: optional `CameraSetConfig` (or YAML path) the caller expects; it must be the rig's (else `ConfigError`).
    A rig never reset is reset once (seed 0) to calibrate; a reset rig is left in its state (board images are visual).
    """
    from perception.multiview import MultiViewMarkerSensor
    from sim_rig.camera import CameraSetConfig, load_camera_set

    if cameras is not None:
        check_camera_set(rig, cameras if isinstance(cameras, CameraSetConfig) else load_camera_set(cameras))
    if len(rig.camera_names) < 2:
        raise ConfigError(f"dual sensor: the rig renders {len(rig.camera_names)} camera(s) {list(rig.camera_names)}; "
                          "3D keypoints need at least 2 (configs/cameras_dual.yaml)")
    cfg = perception if isinstance(perception, MultiViewConfig) else load_multiview_config(perception)
    fiber = rig.fiber_config
    cfg = cfg.model_copy(update={"tracking": cfg.tracking.model_copy(update={"n_markers": fiber.n_markers})})
    calibrations = ensure_dual_calibration(rig, cfg, cache_root)
    return MultiViewMarkerSensor(cfg, calibrations, fiber.length_m / (fiber.n_markers - 1))
