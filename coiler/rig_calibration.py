"""Camera calibration on the simulated cell: board images → camera pose, its check against the rendered pose, and a cache.

As on a real cell, the pose is estimated from images of a ChArUco board laid on the table (never read from the
simulator). The result is cached under ``<runs_root>/calibration/<hash>.json``, the hash covering the camera config and
the calibration settings, so a changed camera is recalibrated. The rig must be reset again after calibrating.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from perception.calibration import CalibrationResult, estimate_camera_pose, save_calibration
from perception.camera_model import CameraPose, Intrinsics, rotation_angle_deg
from perception.config import PerceptionConfig, load_perception_config


def calibrate_rig(rig, cfg: PerceptionConfig) -> tuple[CalibrationResult, list[np.ndarray]]:
    """Board images from a reset `SimRig` and the estimated camera pose (raises `CalibrationError` on failure)."""
    from sim_rig.board import capture_board_images

    images = capture_board_images(rig, cfg.calibration)
    intrinsics = Intrinsics.from_camera_config(rig.camera_config, cfg.detection.pixel_offset_px)
    return estimate_camera_pose(images, intrinsics, cfg.calibration), images


def pose_error(result: CalibrationResult, camera_config) -> tuple[float, float]:
    """(camera centre error mm, rotation error deg) of an estimate against a `CameraConfig`'s pose (simulation check)."""
    truth = CameraPose.from_look_at(camera_config.position_m, camera_config.look_at_m, camera_config.up)
    return (float(np.linalg.norm(result.pose.centre_m - truth.centre_m) * 1e3), rotation_angle_deg(result.pose.rotation_tc, truth.rotation_tc))


def ensure_calibration(rig, runs_root: Path) -> Path:
    """Path of a calibration file valid for this rig's camera; calibrates (and caches) when there is none."""
    cfg = load_perception_config(None)
    key = json.dumps([rig.camera_config.model_dump(mode="json"), cfg.calibration.model_dump(mode="json")], sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    path = Path(runs_root) / "calibration" / f"camera_{digest}.json"
    if not path.is_file():
        print(f"calibrating the camera from ChArUco board images -> {path}", file=sys.stderr)
        rig.reset(0)
        result, _ = calibrate_rig(rig, cfg)
        save_calibration(path, result, command="coiler run (automatic calibration)")
        print(f"  reprojection error {result.reprojection_rms_px:.3f} px over {result.n_corners} corners", file=sys.stderr)
    return path
