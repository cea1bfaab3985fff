"""Camera calibration on the simulated cell: board images → camera pose, its check against the rendered pose, and a cache.

As on a real cell, the pose is estimated from images of a ChArUco board laid on the table (never read from the
simulator). The result is cached in the user-level cache (``$COILER_CACHE``, see `coiler.cache`) as
``calibration/camera_<hash>.json``, the hash covering the camera config and the calibration settings: every batch, run and
collection with the same camera shares one file, and a changed camera is recalibrated. The file is written atomically, so
parallel workers that calibrate at the same time never read a half-written one. The rig must be reset again after calibrating.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from coiler.cache import TMP_SUFFIX, cache_dir
from perception.calibration import CalibrationResult, estimate_camera_pose, save_calibration
from perception.camera_model import CameraPose, Intrinsics, rotation_angle_deg
from perception.config import PerceptionConfig, load_perception_config


def calibrate_rig(rig, cfg: PerceptionConfig) -> tuple[CalibrationResult, list[np.ndarray]]:
    """Board images from a reset `SimRig` and the estimated camera pose (raises `CalibrationError` on failure).

    The boards are imaged on the cleared table (no fiber, markers or arm in view), as a cell is calibrated: so the
    pose, which the cache shares between all runs with one camera configuration, does not depend on which fiber the
    rig happened to hold (with the fiber and arm in view, a 1.0 m fiber's case4 trial gave 19.3 or 20.6 cm depending on
    whether a 0.6 m or a 1.0 m rig had made the cached calibration).
    """
    from coiler.sim_board import capture_board_images

    with rig.cleared_table():
        images = capture_board_images(rig, cfg.calibration)
    intrinsics = Intrinsics.from_camera_config(rig.camera_config, cfg.detection.pixel_offset_px)
    return estimate_camera_pose(images, intrinsics, cfg.calibration), images


def pose_error(result: CalibrationResult, camera_config) -> tuple[float, float]:
    """(camera centre error mm, rotation error deg) of an estimate against a `CameraConfig`'s pose (simulation check)."""
    truth = CameraPose.from_look_at(camera_config.position_m, camera_config.look_at_m, camera_config.up)
    return (float(np.linalg.norm(result.pose.centre_m - truth.centre_m) * 1e3), rotation_angle_deg(result.pose.rotation_tc, truth.rotation_tc))


CALIBRATION_METHOD = "cleared-table-1"  # in the cache key: a calibration made another way is not reused


def calibration_cache_path(camera_config, cache_root: Path | None = None) -> Path:
    """Where the calibration for ``camera_config`` is cached (under ``cache_root``, default `coiler.cache.cache_dir`)."""
    cfg = load_perception_config(None)
    key = json.dumps([camera_config.model_dump(mode="json"), cfg.calibration.model_dump(mode="json"), CALIBRATION_METHOD], sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return Path(cache_root if cache_root is not None else cache_dir()) / "calibration" / f"camera_{digest}.json"


def ensure_calibration(rig, cache_root: Path | None = None) -> Path:
    """Path of a calibration file valid for this rig's camera; calibrates (and caches, atomically) when there is none."""
    path = calibration_cache_path(rig.camera_config, cache_root)
    if not path.is_file():
        print(f"calibrating the camera from ChArUco board images -> {path}", file=sys.stderr)
        rig.reset(0)
        result, _ = calibrate_rig(rig, load_perception_config(None))
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
        os.close(fd)
        try:
            save_calibration(tmp, result, command="coiler (automatic calibration)")
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        print(f"  reprojection error {result.reprojection_rms_px:.3f} px over {result.n_corners} corners", file=sys.stderr)
    return path
