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
from coiler.core.checks import check_writable_dir
from coiler.core.geometry import rotation_angle_deg
from perception.calibration import CalibrationError, CalibrationResult, estimate_camera, estimate_camera_pose, load_calibration, save_calibration
from perception.camera_model import CameraPose, Intrinsics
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
        check_writable_dir(path.parent, "calibration cache folder ($COILER_CACHE)")  # before the calibration's work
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


# ------------------------------------------------------------------------------------------- the two-arm cell
DUAL_CALIBRATION_METHOD = "dual-cleared-cell-posed-boards-1"  # in the cache key, as CALIBRATION_METHOD
BOARD_GRID = 24  # the tilted board's mesh cells per side (`coiler.sim_board.place_board`)


def capture_board_views(rig, calibration) -> list[list[np.ndarray]]:
    """Per camera of a reset `DualArmRig` (``rig.camera_names`` order), one RGB image per board placement of
    ``calibration``, taken in the cleared cell (no fiber, arms parked); the rig is left as it was (the board is visual)."""
    from coiler.sim_board import place_board

    out: list[list[np.ndarray]] = [[] for _ in rig.camera_names]
    with rig.cleared_table():
        for placement in calibration.placements:
            board = place_board(rig.client, calibration.board, placement, grid=BOARD_GRID)
            try:
                for v, frame in enumerate(rig.capture_views()):
                    out[v].append(frame.rgb.copy())
            finally:
                board.remove()
    return out


def calibrate_dual_rig(rig, cfg) -> tuple[list[CalibrationResult], list[list[np.ndarray]]]:
    """Every camera of a reset `DualArmRig` from board images rendered in it (``cfg``: a `MultiViewConfig`).

    Per camera, from one image per (tilted) placement: intrinsics and pose together (`estimate_camera`,
    ``calibration.intrinsics: estimate``), or the pose alone with the camera config's intrinsics (``config``, PnP as the
    planar cell). Returns (results, images) in ``rig.camera_names`` order; raises `CalibrationError` naming the camera
    when one fails (also when an estimated focal length is off the nominal one by more than ``max_focal_error_fraction``).
    """
    cal = cfg.calibration
    images = capture_board_views(rig, cal)
    results = []
    for name, cam, imgs in zip(rig.camera_names, rig.camera_set.cameras.values(), images):
        nominal = Intrinsics.from_camera_config(cam, cfg.detection.pixel_offset_px)
        try:
            if cal.intrinsics == "estimate":
                result = estimate_camera(imgs, nominal, cal)
                k = result.intrinsics
                worst = max(abs(k.fx_px / nominal.fx_px - 1.0), abs(k.fy_px / nominal.fy_px - 1.0))
                if worst > cal.max_focal_error_fraction:
                    raise CalibrationError(f"focal length {k.fx_px:.1f}/{k.fy_px:.1f} px is {100 * worst:.1f} % off the nominal "
                                           f"{nominal.fx_px:.1f} px (max_focal_error_fraction = {cal.max_focal_error_fraction})")
            else:
                result = estimate_camera_pose(imgs, nominal, cal)
        except CalibrationError as err:
            raise CalibrationError(f"camera '{name}': {err}") from None
        results.append(result)
    return results, images


def intrinsics_error(result: CalibrationResult, camera_config) -> dict[str, float]:
    """Estimated minus configured fx, fy, cx, cy (px) of one camera (simulation check)."""
    k = result.intrinsics
    return {"fx_px": k.fx_px - camera_config.fx_px, "fy_px": k.fy_px - camera_config.fy_px,
            "cx_px": k.cx_px - camera_config.cx_px, "cy_px": k.cy_px - camera_config.cy_px}


def dual_calibration_cache_path(camera_config, cfg, cache_root: Path | None = None) -> Path:
    """Where one camera's calibration in the two-arm cell is cached: keyed by the camera config, the calibration
    settings (board, placements, intrinsics mode) and the pixel offset (``cfg``: a `MultiViewConfig`)."""
    key = json.dumps([camera_config.model_dump(mode="json"), cfg.calibration.model_dump(mode="json"),
                      list(cfg.detection.pixel_offset_px), DUAL_CALIBRATION_METHOD], sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    return Path(cache_root if cache_root is not None else cache_dir()) / "calibration" / f"camera_dual_{digest}.json"


def write_calibration_atomic(path: Path, result: CalibrationResult, command: str) -> None:
    """Write a calibration file so that parallel readers never see a half-written one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    os.close(fd)
    try:
        save_calibration(tmp, result, command=command)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def ensure_dual_calibration(rig, cfg, cache_root: Path | None = None) -> list[CalibrationResult]:
    """The calibration of every camera of a `DualArmRig` (``rig.camera_names`` order), from the cache or made now.

    A rig never reset is reset once (seed 0); otherwise its state is left as it was (the board images are visual only).
    """
    paths = [dual_calibration_cache_path(cam, cfg, cache_root) for cam in rig.camera_set.cameras.values()]
    if all(p.is_file() for p in paths):
        return [load_calibration(p) for p in paths]
    check_writable_dir(paths[0].parent, "calibration cache folder ($COILER_CACHE)")  # before the calibration's work
    print(f"calibrating the cell's {len(paths)} cameras from ChArUco board images -> {paths[0].parent}", file=sys.stderr)
    if rig.fiber is None:
        rig.reset(0)
    results, _ = calibrate_dual_rig(rig, cfg)
    for name, path, result in zip(rig.camera_names, paths, results):
        write_calibration_atomic(path, result, "coiler (automatic calibration, two-arm cell)")
        print(f"  {name}: reprojection error {result.reprojection_rms_px:.3f} px over {result.n_corners} corners", file=sys.stderr)
    return results
