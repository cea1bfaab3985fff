"""Pinhole camera model: projection of table-frame points and back-projection of pixels onto the table.

Conventions (OpenCV): the camera frame has x right, y down, z along the optical axis; pixel coordinates
(u, v) are in index space (the centre of pixel column i is u = i). The extrinsics map table-frame points
into the camera frame, p_c = R · p_t + t. The table frame has its origin on the table surface, z up.

`pixel_offset_px` is added to every *measured* image coordinate before the intrinsics are applied. On a
real camera it is (0, 0) — intrinsic calibration absorbs any offset in (cx, cy). For PyBullet's
TinyRenderer, with the projection matrix built from (fx, fy, cx, cy) in the usual OpenGL way, a sphere of
known centre appears 1 px too high (measured: centroid - ideal projection = (-0.01 ± 0.07, -1.00 ± 0.06) px
over 6 beads), so the renderer needs (0, +1); the customary +0.5 px pixel-centre correction would leave a
constant ~1 mm bias on the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coiler.core.schemas import CameraConfig


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (px) of an undistorted image of width_px × height_px, plus the measured-pixel offset."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int
    pixel_offset_px: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def from_camera_config(cls, cfg: CameraConfig, pixel_offset_px: tuple[float, float] = (0.0, 0.0)) -> Intrinsics:
        """The intrinsics part of a `CameraConfig` (its pose is ignored: the pose is estimated by calibration)."""
        return cls(cfg.fx_px, cfg.fy_px, cfg.cx_px, cfg.cy_px, cfg.width_px, cfg.height_px, tuple(pixel_offset_px))

    @property
    def matrix(self) -> np.ndarray:
        """K (3, 3)."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    def correct(self, uv: np.ndarray) -> np.ndarray:
        """Measured pixel coordinates (N, 2) → ideal pinhole coordinates (adds `pixel_offset_px`)."""
        return np.asarray(uv, dtype=np.float64) + np.asarray(self.pixel_offset_px, dtype=np.float64)


@dataclass(frozen=True)
class CameraPose:
    """Extrinsics: rotation_tc (3, 3) and translation_tc_m (3,) with p_camera = rotation_tc · p_table + translation_tc_m."""

    rotation_tc: np.ndarray
    translation_tc_m: np.ndarray

    @property
    def centre_m(self) -> np.ndarray:
        """Camera centre in the table frame (3,), metres."""
        return -self.rotation_tc.T @ self.translation_tc_m

    @classmethod
    def from_look_at(cls, position_m, look_at_m, up) -> CameraPose:
        """The pose of a camera at position_m looking at look_at_m with image-up along `up` (gluLookAt semantics)."""
        c = np.asarray(position_m, dtype=np.float64)
        z = np.asarray(look_at_m, dtype=np.float64) - c
        z /= np.linalg.norm(z)
        u = np.asarray(up, dtype=np.float64)
        y = -(u - u.dot(z) * z)
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
        rot = np.stack([x, y, z])
        return cls(rot, -rot @ c)


class PinholeCamera:
    """Intrinsics + extrinsics: `project` table points to pixels, `back_project` pixels onto a plane z = const."""

    def __init__(self, intrinsics: Intrinsics, pose: CameraPose) -> None:
        self.intrinsics = intrinsics
        self.pose = pose
        self._k_inv = np.linalg.inv(intrinsics.matrix)
        self._r_ct = pose.rotation_tc.T  # camera → table
        self.centre_m = pose.centre_m

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Table points (N, 3) → *measured* pixel coordinates (N, 2) (i.e. minus the pixel offset)."""
        pc = np.asarray(points_m, dtype=np.float64) @ self.pose.rotation_tc.T + self.pose.translation_tc_m
        uv = pc[:, :2] / pc[:, 2:3]
        k = self.intrinsics
        uv = uv * (k.fx_px, k.fy_px) + (k.cx_px, k.cy_px)
        return uv - np.asarray(k.pixel_offset_px)

    def rays(self, uv_measured: np.ndarray) -> np.ndarray:
        """Measured pixels (N, 2) → ray directions (N, 3) in the table frame, scaled so that the camera-z component is 1."""
        uv = self.intrinsics.correct(uv_measured)
        homog = np.column_stack([uv, np.ones(len(uv))])
        return (homog @ self._k_inv.T) @ self._r_ct.T

    def back_project(self, uv_measured: np.ndarray, plane_z_m: float) -> np.ndarray:
        """Intersect the rays of measured pixels (N, 2) with the plane z = plane_z_m; returns (N, 3) table points.

        Rays parallel to the plane (|d_z| < 1e-9) give NaN rows, never an exception.
        """
        d = self.rays(uv_measured)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (plane_z_m - self.centre_m[2]) / d[:, 2]
        s = np.where(np.abs(d[:, 2]) < 1e-9, np.nan, s)
        return self.centre_m + s[:, None] * d

    def at_depth(self, uv_measured: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """Points (N, 3) in the table frame on the rays of (N, 2) pixels at camera-z depth depth_m (N,)."""
        return self.centre_m + np.asarray(depth_m, dtype=np.float64)[:, None] * self.rays(uv_measured)
