"""Camera-pose calibration from a ChArUco board on the table, and the calibration file the loop loads.

The board lies face up at known places on the table (`CalibrationConfig.placements`, one image each); its
ChArUco corners are detected with `cv2.aruco.CharucoDetector`, moved to ideal pinhole coordinates (the renderer's
pixel offset), and the table-to-camera pose is solved with `cv2.solvePnP` (IPPE for the planar start, then
Levenberg–Marquardt refinement). Intrinsics come from config, as on a real cell where they are calibrated once.

File format (JSON): {"format": "coiler-camera-calibration", "version": 1, "rotation_tc": 3×3,
"translation_tc_m": 3, "camera_centre_m": 3, "intrinsics": {...}, "reprojection_rms_px", "n_corners",
"created_utc", "command"}.
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from coiler.core.errors import CoilerError
from perception.camera_model import CameraPose, Intrinsics
from perception.config import BoardConfig, BoardPlacement, CalibrationConfig

FORMAT = "coiler-camera-calibration"
VERSION = 1


class CalibrationError(CoilerError):
    """Calibration failed (board not found, too few corners, reprojection error too large) or its file is bad."""


@dataclass(frozen=True)
class CalibrationResult:
    """An estimated camera pose with its quality: reprojection_rms_px over n_corners ChArUco corners."""

    pose: CameraPose
    intrinsics: Intrinsics
    reprojection_rms_px: float
    n_corners: int


def make_board(cfg: BoardConfig) -> cv2.aruco.CharucoBoard:
    """The OpenCV ChArUco board described by `cfg`."""
    name = cfg.dictionary
    if not name.startswith("DICT_") or not hasattr(cv2.aruco, name):
        raise CalibrationError(f"board dictionary '{name}': not a cv2.aruco predefined dictionary (e.g. DICT_4X4_50)")
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    return cv2.aruco.CharucoBoard((cfg.squares_x, cfg.squares_y), cfg.square_length_m, cfg.marker_length_m, dictionary)


def board_image(cfg: BoardConfig) -> np.ndarray:
    """The board's printable image (H, W) uint8, texture_px_per_square per square; pixel (col, row) ↔ board (x, y)."""
    ppsq = cfg.texture_px_per_square
    return make_board(cfg).generateImage((cfg.squares_x * ppsq, cfg.squares_y * ppsq), marginSize=0, borderBits=1)


def board_to_table(placement: BoardPlacement) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) with p_table = R · p_board + t for a board face up at `placement` (tilted: `PosedBoardPlacement`)."""
    c, s = np.cos(placement.yaw_rad), np.sin(placement.yaw_rad)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    roll, pitch = getattr(placement, "roll_rad", 0.0), getattr(placement, "pitch_rad", 0.0)
    if roll or pitch:
        cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        rz = rz @ ry @ rx
    return rz @ np.diag([1.0, -1.0, -1.0]), np.asarray(placement.origin_m, dtype=np.float64)


def _board_corners(rgb: np.ndarray, board_cfg: BoardConfig) -> tuple[np.ndarray, np.ndarray]:
    """ChArUco corners of one image: board-frame points (K, 3) and measured pixels (K, 2); K may be 0."""
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
        raise CalibrationError(f"calibration image: expected an (H, W, 3) array, got shape {getattr(rgb, 'shape', None)}")
    board = make_board(board_cfg)
    gray = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ids is None or len(ids) == 0:
        return np.zeros((0, 3)), np.zeros((0, 2))
    return board.getChessboardCorners()[ids.reshape(-1)].astype(np.float64), corners.reshape(-1, 2).astype(np.float64)


def detect_board_corners(rgb: np.ndarray, board_cfg: BoardConfig, placement: BoardPlacement) -> tuple[np.ndarray, np.ndarray]:
    """ChArUco corners of one image (H, W, 3) uint8: table-frame points (K, 3) and measured pixels (K, 2); K may be 0."""
    obj, uv = _board_corners(rgb, board_cfg)
    if len(obj) == 0:
        return obj, uv
    r_tb, t_tb = board_to_table(placement)
    return obj @ r_tb.T + t_tb, uv


def estimate_camera(images: list[np.ndarray], initial: Intrinsics, cfg: CalibrationConfig) -> CalibrationResult:
    """Intrinsics (fx, fy, cx, cy) and pose together from one image per placement of boards at known, differently
    tilted poses (`PosedBoardPlacement`): all their corners form one non-coplanar 3D target in the table frame, solved
    by `cv2.calibrateCamera` (Levenberg–Marquardt from ``initial``, the lens taken as distortion-free — the simulator's
    pinhole; a real cell would free k1, k2). ``initial`` also gives the image size and the pixel offset. Raises
    `CalibrationError` as `estimate_camera_pose`.

    Why jointly: Zhang's method (each view its own board pose) from ~8 tilted views left the oblique camera's focal
    length 7 px off (the views too alike to separate focal length from distance); with the placements known the target
    spans the work volume in depth and the focal length is fixed to < 1 px (measured on the two-arm cell).
    """
    if len(images) != len(cfg.placements):
        raise CalibrationError(f"calibration: {len(images)} images for {len(cfg.placements)} board placements")
    objs, imgs = [], []
    for i, (rgb, placement) in enumerate(zip(images, cfg.placements)):
        obj, uv = detect_board_corners(rgb, cfg.board, placement)
        if len(obj) == 0:
            raise CalibrationError(f"calibration board not found in image {i} (placement origin_m={list(placement.origin_m)})")
        objs.append(obj)
        imgs.append(initial.correct(uv))
    obj, img = np.vstack(objs), np.vstack(imgs)
    if len(obj) < max(cfg.min_corners, 12):
        raise CalibrationError(f"calibration board: only {len(obj)} ChArUco corners found (need >= {max(cfg.min_corners, 12)})")
    if np.linalg.svd(obj - obj.mean(axis=0), compute_uv=False)[-1] < 1e-3 * np.sqrt(len(obj)):
        raise CalibrationError("calibration: the board placements are coplanar; estimating the intrinsics needs tilted ones")
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2
             | cv2.CALIB_FIX_K3)
    try:
        rms, k, _, rvecs, tvecs = cv2.calibrateCamera([obj.astype(np.float32)], [img.astype(np.float32)],
                                                      (initial.width_px, initial.height_px), initial.matrix.copy(), np.zeros(5), flags=flags)
    except cv2.error as err:
        raise CalibrationError(f"calibration: cv2.calibrateCamera failed ({str(err).strip().splitlines()[-1]})") from None
    if not np.isfinite(rms) or rms > cfg.max_reprojection_error_px or not np.all(np.isfinite(k)):
        raise CalibrationError(
            f"calibration: reprojection error {rms:.3f} px over {len(obj)} corners exceeds max_reprojection_error_px = {cfg.max_reprojection_error_px}"
        )
    intr = Intrinsics(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), initial.width_px, initial.height_px,
                      tuple(initial.pixel_offset_px))
    pose = CameraPose(cv2.Rodrigues(rvecs[0])[0], np.asarray(tvecs[0], dtype=np.float64).reshape(3))
    if pose.centre_m[2] <= 0:
        raise CalibrationError("calibration: the estimated camera is below the table (board placement upside down?)")
    return CalibrationResult(pose, intr, float(rms), len(obj))


def estimate_camera_pose(images: list[np.ndarray], intrinsics: Intrinsics, cfg: CalibrationConfig) -> CalibrationResult:
    """Camera pose in the table frame from one image per `cfg.placements` entry; raises `CalibrationError` on failure.

    All corners of all images are solved together (IPPE start when coplanar, else SQPnP; then LM refinement).
    """
    if len(images) != len(cfg.placements):
        raise CalibrationError(f"calibration: {len(images)} images for {len(cfg.placements)} board placements")
    objs, imgs = [], []
    for i, (rgb, placement) in enumerate(zip(images, cfg.placements)):
        obj, uv = detect_board_corners(rgb, cfg.board, placement)
        if len(obj) == 0:
            raise CalibrationError(f"calibration board not found in image {i} (placement origin_m={list(placement.origin_m)})")
        objs.append(obj)
        imgs.append(intrinsics.correct(uv))
    obj, img = np.vstack(objs), np.vstack(imgs)
    n = len(obj)
    if n < cfg.min_corners:
        raise CalibrationError(f"calibration board: only {n} ChArUco corners found (need >= {cfg.min_corners})")
    k = intrinsics.matrix
    flags = cv2.SOLVEPNP_IPPE if np.ptp(obj[:, 2]) < 1e-9 else cv2.SOLVEPNP_SQPNP
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, None, flags=flags)
    if not ok:
        raise CalibrationError("calibration: solvePnP found no pose for the detected board corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, k, None, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, None)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    if not np.isfinite(rms) or rms > cfg.max_reprojection_error_px:
        raise CalibrationError(
            f"calibration: reprojection error {rms:.3f} px over {n} corners exceeds max_reprojection_error_px = {cfg.max_reprojection_error_px}"
        )
    pose = CameraPose(cv2.Rodrigues(rvec)[0], tvec.reshape(3).astype(np.float64))
    if pose.centre_m[2] <= 0:
        raise CalibrationError("calibration: the estimated camera is below the table (board placement upside down?)")
    return CalibrationResult(pose, intrinsics, rms, n)


def save_calibration(path: Path | str, result: CalibrationResult, command: str = "") -> Path:
    """Write `result` as JSON to `path` (parents created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    k = result.intrinsics
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "rotation_tc": result.pose.rotation_tc.tolist(),
        "translation_tc_m": result.pose.translation_tc_m.tolist(),
        "camera_centre_m": result.pose.centre_m.tolist(),
        "intrinsics": {
            "fx_px": k.fx_px, "fy_px": k.fy_px, "cx_px": k.cx_px, "cy_px": k.cy_px,
            "width_px": k.width_px, "height_px": k.height_px, "pixel_offset_px": list(k.pixel_offset_px),
        },
        "reprojection_rms_px": result.reprojection_rms_px,
        "n_corners": result.n_corners,
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": command,
    }
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return path


def load_calibration(path: Path | str) -> CalibrationResult:
    """Read a calibration file; a missing, unreadable or malformed one raises a one-line `CalibrationError`."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: calibration file not found (run `coiler calibrate` first)")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CalibrationError(f"{path}: not a readable JSON calibration file ({type(err).__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CalibrationError(f"{path}: not a coiler camera calibration (field 'format' must be '{FORMAT}')")
    if doc.get("version") != VERSION:
        raise CalibrationError(f"{path}: field 'version': expected {VERSION}, got {doc.get('version')!r}")
    try:
        rot = np.asarray(doc["rotation_tc"], dtype=np.float64)
        tr = np.asarray(doc["translation_tc_m"], dtype=np.float64)
        ki = doc["intrinsics"]
        intr = Intrinsics(
            float(ki["fx_px"]), float(ki["fy_px"]), float(ki["cx_px"]), float(ki["cy_px"]),
            int(ki["width_px"]), int(ki["height_px"]), tuple(float(v) for v in ki["pixel_offset_px"]),
        )
        rms = float(doc["reprojection_rms_px"])
        n = int(doc["n_corners"])
    except KeyError as err:
        raise CalibrationError(f"{path}: field {err.args[0]!r}: missing (required)") from None
    except (TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: malformed field value ({err})") from None
    if rot.shape != (3, 3) or tr.shape != (3,) or not (np.all(np.isfinite(rot)) and np.all(np.isfinite(tr))):
        raise CalibrationError(f"{path}: field 'rotation_tc' must be 3×3 and 'translation_tc_m' 3 finite numbers")
    if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0:
        raise CalibrationError(f"{path}: field 'rotation_tc' is not a rotation matrix")
    if len(intr.pixel_offset_px) != 2 or min(intr.fx_px, intr.fy_px) <= 0:
        raise CalibrationError(f"{path}: field 'intrinsics': focal lengths must be > 0 and pixel_offset_px two numbers")
    return CalibrationResult(CameraPose(rot, tr), intr, rms, n)
