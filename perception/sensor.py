"""`MarkerSensor`: camera frames → ordered, tracked fiber keypoints (implements `coiler.core.interfaces.KeypointSensor`).

Per frame: check the image, segment the marker beads (`detection`), back-project their centroids through the
calibrated camera onto the plane of the bead centres (z = `marker_centre_height_m`) — or, for a bead the depth
image shows lifted off the table, to its depth — and hand the table-frame points to the tracker (`tracking`),
which orders them from the clip, keeps identities and fills in hidden markers. With `output_dims = 3` the
height comes from the depth image (nearest depth in the blob plus the bead radius, along the pixel's ray); a
marker without depth keeps the plane height. With 2D output a marker that the depth image shows more than
`lost_above_m` above the table makes the frame ``lost``: the fiber has left the plane the 2D keypoints live in. `step` never raises: any
problem with a frame gives status `lost` with the reason in `last_reason`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from coiler.core.schemas import CameraConfig, FiberConfig
from coiler.core.types import Frame, Keypoints, SensorStatus
from perception.calibration import CalibrationError, CalibrationResult, load_calibration
from perception.camera_model import PinholeCamera
from perception.config import PerceptionConfig, load_perception_config
from perception.detection import Detections, MarkerDetector, pixel_box
from perception.tracking import MarkerTracker, TrackResult


class MarkerSensor:
    """Keypoint sensor for the 13 fiber markers.

    cfg: perception settings; calibration: the camera (intrinsics + estimated pose); spacing_m: arc length between
    neighbouring markers (fiber length / (n_markers − 1)); clip_xy_m: (2,) table-frame xy of the clip (marker 0);
    clip_heading_rad: optional direction the clamp holds the fiber in (rad from table +x), known from the cell.
    """

    def __init__(
        self, cfg: PerceptionConfig, calibration: CalibrationResult, spacing_m: float, clip_xy_m, clip_heading_rad: float | None = None
    ) -> None:
        self.cfg = cfg
        self.camera = PinholeCamera(calibration.intrinsics, calibration.pose)
        self.n = cfg.tracking.n_markers
        self.dims = cfg.output_dims
        self._plane_z = cfg.detection.marker_centre_height_m
        self._shape = (calibration.intrinsics.height_px, calibration.intrinsics.width_px, 3)
        clip_xy = np.asarray(clip_xy_m, dtype=np.float64).reshape(2)
        self.detector = MarkerDetector(cfg.detection, self._expected_area_px(clip_xy))
        self.tracker = MarkerTracker(cfg.tracking, spacing_m, clip_xy, clip_heading_rad)
        k = calibration.intrinsics
        px_per_m = math.sqrt(k.fx_px * k.fy_px) / max(float(self.camera.centre_m[2] - self._plane_z), 1e-3)
        self._roi_margin_px = (cfg.tracking.gate_max_m + cfg.detection.marker_diameter_m) * px_per_m * 1.5 + 3.0
        self._z = np.full(self.n, self._plane_z)
        self.last_reason = ""
        self.last_track: TrackResult | None = None
        self.last_detections: Detections = Detections.empty()
        self.last_search_px = 0  # pixels the last frame's detection searched (the whole image without a track)

    @classmethod
    def from_files(
        cls,
        calibration_path: Path | str,
        fiber: FiberConfig,
        clip_xy_m,
        config_path: Path | str | None = None,
        camera: CameraConfig | None = None,
        clip_heading_rad: float | None = None,
    ) -> MarkerSensor:
        """Build from a calibration file, the fiber config (marker count and spacing) and configs/perception.yaml (or a path).

        camera: if given, its intrinsics must be the ones the calibration was made with (else a `CalibrationError`:
        the pose would not fit). A missing / corrupt file raises a one-line `CoilerError` here, at start-up.
        """
        cfg = load_perception_config(config_path)
        if cfg.tracking.n_markers != fiber.n_markers:
            cfg = cfg.model_copy(update={"tracking": cfg.tracking.model_copy(update={"n_markers": fiber.n_markers})})
        calib = load_calibration(calibration_path)
        if camera is not None:
            k = calib.intrinsics
            mine = (k.fx_px, k.fy_px, k.cx_px, k.cy_px, k.width_px, k.height_px)
            theirs = (camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px, camera.width_px, camera.height_px)
            if not np.allclose(mine, theirs, rtol=0.0, atol=1e-6):
                raise CalibrationError(
                    f"{calibration_path}: made for intrinsics (fx, fy, cx, cy, w, h) = {mine}, the camera config has {theirs}: recalibrate"
                )
        return cls(cfg, calib, fiber.length_m / (fiber.n_markers - 1), clip_xy_m, clip_heading_rad)

    def _expected_area_px(self, clip_xy: np.ndarray) -> float:
        """Pixel area of one bead near the clip: π (f r / Z)², Z its camera depth."""
        p = np.array([[clip_xy[0], clip_xy[1], self._plane_z]])
        z_cam = float((p @ self.camera.pose.rotation_tc.T + self.camera.pose.translation_tc_m)[0, 2])
        k = self.camera.intrinsics
        r_px = 0.5 * self.cfg.detection.marker_diameter_m * math.sqrt(k.fx_px * k.fy_px) / max(z_cam, 1e-6)
        return math.pi * r_px**2

    def reset(self) -> None:
        """Forget the track (a new trial)."""
        self.tracker.reset()
        self._z = np.full(self.n, self._plane_z)
        self.last_reason = ""
        self.last_track = None

    def _check_frame(self, frame) -> str:
        rgb = getattr(frame, "rgb", None)
        if not isinstance(rgb, np.ndarray):
            return "frame has no RGB image"
        if rgb.shape != self._shape:
            return f"frame shape {rgb.shape} != calibrated {self._shape}"
        if rgb.dtype != np.uint8:
            return f"frame dtype {rgb.dtype} != uint8"
        return ""

    def step(self, frames: Sequence[Frame], gripper_positions_m: np.ndarray | None = None) -> Keypoints:
        """Keypoints of one tick's frames (this sensor's one camera: exactly one frame): positions_m (N, output_dims),
        confidence (N,), status, the frame's timestamp.

        gripper_positions_m: optional (1, 3) table-frame TCP position of the gripper (from joint state + forward
        kinematics; its x, y are used), where the last marker is held; it anchors the fill-in while the arm hides the
        fiber's end. Not needed otherwise.
        """
        frame = frames[0] if isinstance(frames, Sequence) and len(frames) == 1 else None
        try:
            ts = float(getattr(frame, "timestamp_s", float("nan")))
        except (TypeError, ValueError):
            ts = float("nan")
        try:
            if frame is None:
                return self._emit(self.tracker.miss(f"expected the frame of 1 camera, got {_count(frames)}"), ts)
            gripper_xy_m = None if gripper_positions_m is None else np.asarray(gripper_positions_m, float)[0, :2]
            problem = self._check_frame(frame)
            if problem:
                return self._emit(self.tracker.miss(problem), ts)
            depth = frame.depth_m if isinstance(frame.depth_m, np.ndarray) and frame.depth_m.shape == self._shape[:2] else None
            det = self._detect(frame.rgb, depth)
            self.last_detections = det
            if len(det) == 0:
                return self._emit(self.tracker.miss("no markers in the frame"), ts)
            xyz = self._points(det)
            track = self.tracker.update(xyz[:, :2], det.weight, gripper_xy_m)
            top = float(np.max(xyz[:, 2])) - self._plane_z
            if self.dims == 2 and top > self.cfg.detection.lost_above_m and track.status != SensorStatus.LOST:
                # the fiber is off the table: planar keypoints (and their identities) are not to be trusted
                track = replace(track, status=SensorStatus.LOST, reason=f"a marker is {top * 1e3:.0f} mm above the table (2D output)")
            if self.dims == 3:
                seen = track.detection_index >= 0
                self._z[seen] = xyz[track.detection_index[seen], 2]
            return self._emit(track, ts)
        except Exception as err:  # noqa: BLE001 - the hot path reports, it never raises
            return self._emit(self.tracker.miss(f"internal error: {type(err).__name__}: {err}"), ts)

    def _roi(self) -> tuple[int, int, int, int] | None:
        """Pixel box (x0, y0, x1, y1) around the tracker's predictions, widened by the largest gate; None = whole image."""
        pred = self.tracker.predicted_m()
        if pred is None:
            return None
        pts = np.column_stack([pred, np.full(len(pred), self._plane_z)])
        uv = self.camera.project(pts)
        if not np.all(np.isfinite(uv)):
            return None
        return pixel_box(uv, self._roi_margin_px, self._shape)

    def _detect(self, rgb: np.ndarray, depth: np.ndarray | None) -> Detections:
        """Detect in the region of interest when tracking (the gate bounds where a marker can be), else everywhere."""
        roi = self._roi()
        if roi is None:
            self.last_search_px = rgb.shape[0] * rgb.shape[1]
            return self.detector.detect(rgb, depth)
        x0, y0, x1, y1 = roi
        self.last_search_px = (x1 - x0) * (y1 - y0)
        det = self.detector.detect(rgb[y0:y1, x0:x1], None if depth is None else depth[y0:y1, x0:x1])
        if len(det) == 0:
            return det
        return Detections(det.uv_px + (x0, y0), det.area_px, det.weight, det.depth_m)

    def _points(self, det: Detections) -> np.ndarray:
        """Table-frame bead centres (M, 3).

        On the bead-centre plane z = marker_centre_height_m (sub-millimetre on the table), except where the depth image
        puts the bead centre (nearest depth in the blob + radius, along the pixel's ray) more than
        `lift_threshold_m` above that plane — a lifted bead back-projected onto the table plane would be off by
        height × (distance from the optical axis) / camera height — and everywhere in 3D output.
        """
        xyz = self.camera.back_project(det.uv_px, self._plane_z)
        good = np.isfinite(det.depth_m)
        if np.any(good):
            r = 0.5 * self.cfg.detection.marker_diameter_m
            from_depth = self.camera.at_depth(det.uv_px[good], det.depth_m[good] + r)
            use = np.ones(len(from_depth), dtype=bool) if self.dims == 3 else (
                from_depth[:, 2] > self._plane_z + self.cfg.detection.lift_threshold_m
            )
            idx = np.nonzero(good)[0][use]
            xyz[idx] = from_depth[use]
        return xyz

    def _emit(self, track: TrackResult, ts: float) -> Keypoints:
        self.last_track = track
        self.last_reason = track.reason
        if self.dims == 2:
            pos = track.positions_m.copy()
        else:
            pos = np.column_stack([track.positions_m, self._z])
        status = track.status if isinstance(track.status, SensorStatus) else SensorStatus.LOST
        return Keypoints(positions_m=pos, confidence=track.confidence.copy(), status=status, timestamp_s=ts)


def _count(frames) -> str:
    """How many frames ``frames`` holds, for a one-line reason (a lone frame or another object: what it is)."""
    return f"{len(frames)} frames" if isinstance(frames, Sequence) else f"a {type(frames).__name__}"
