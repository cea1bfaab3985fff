"""The rigs' fixed cameras (the planar cell's overhead one, the two-arm cell's set): exact pinholes rendered headless with PyBullet's TinyRenderer.

Intrinsics. Like a Kinect v2 colour camera (1920×1080, fx = fy ≈ 1081.37 px, principal point at the centre),
scaled to the render size by `kinect_v2_intrinsics`: the centred crop with the render's aspect ratio is
scaled uniformly (640×480: the central 1440×1080, × 4/9 → fx = fy = 480.61 px, 67.4° × 53.0° field of view).

Pixel convention (OpenCV): pixel (i, j) is the unit square centred on u = i, v = j, so a point projects to
u = fx·X/Z + cx, v = fy·Y/Z + cy (camera frame x right, y down, z forward). The projection matrix below is
built from exactly that, and then corrected for TinyRenderer's own convention, measured (tests/test_camera.py):
with the textbook OpenGL matrix (principal point term 1 − 2cx/W, 2cy/H − 1) small spheres render at
(u, v) = ideal + (0.0, −1.0) px, i.e. the renderer samples pixel centres at (u + 0, v + 1) rather than the usual
+0.5; `RENDERER_OFFSET_PX` shifts the principal point used in the matrix so that rendered images obey the
configured intrinsics with *no* offset — perception on this rig needs pixel offset (0, 0), as on a real camera.

Cost. TinyRenderer's time grows with the screen area of big triangles (measured at 640×480: 49–62 ms with the
table visible, 6 ms for fiber and markers alone).
The table is therefore not rendered: pixels the renderer leaves empty (z-buffer = 1) are filled with the
table's colour and with the exact metric depth of the table plane along that pixel's ray (both precomputed
once, the camera is fixed). The fiber, the markers and the arm are rendered, so the arm does occlude markers.
Anything else placed on the table (the calibration board) is rendered normally. No shadows.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load
from coiler.core.geometry import look_at_rotation
from coiler.core.schemas import CameraConfig
from coiler.core.types import Frame

#: Kinect v2 colour camera (1920×1080): focal length (px) and principal point (px, OpenCV convention).
KINECT_V2 = {"width_px": 1920, "height_px": 1080, "fx_px": 1081.37, "fy_px": 1081.37, "cx_px": 959.5, "cy_px": 539.5}
#: TinyRenderer's sampling offset (du, dv) px relative to the OpenCV convention, measured in tests/test_camera.py.
RENDERER_OFFSET_PX = (0.0, 1.0)


class CameraSetConfig(StrictModel):
    """A cell's fixed cameras (configs/cameras_dual.yaml): name → `CameraConfig`, in render order.

    The camera named ``overhead`` is the one `capture()` renders (the video); the poses and intrinsics here are what the
    simulator renders with — perception uses the ones estimated from the calibration board images.
    """

    cameras: dict[str, CameraConfig] = Field(min_length=1, description="camera name → CameraConfig; one named 'overhead'")

    @model_validator(mode="after")
    def _names(self) -> CameraSetConfig:
        for name in self.cameras:
            if not name or not name.replace("_", "").isalnum():
                raise ValueError(f"camera name {name!r}: letters, digits and '_' only")
        if "overhead" not in self.cameras:
            raise ValueError(f"cameras: one must be named 'overhead' (the video view), got {list(self.cameras)}")
        return self


def load_camera_set(path: Path | str | None = None) -> CameraSetConfig:
    """configs/cameras_dual.yaml (or ``path``); one-line `ConfigError` on any problem."""
    return load(CameraSetConfig, config_root() / "cameras_dual.yaml" if path is None else path)


def kinect_v2_intrinsics(width_px: int, height_px: int) -> dict[str, float]:
    """fx, fy, cx, cy (px) of a Kinect v2 colour camera cropped to the aspect ratio of width×height and scaled to it.

    The crop is centred; continuous image coordinates scale as (u + 0.5)·s − 0.5 (pixel centres at integers).
    """
    kw, kh = KINECT_V2["width_px"], KINECT_V2["height_px"]
    s = min(kw / width_px, kh / height_px)  # source pixels per rendered pixel
    crop_w, crop_h = width_px * s, height_px * s
    x0, y0 = 0.5 * (kw - crop_w), 0.5 * (kh - crop_h)
    return {
        "fx_px": KINECT_V2["fx_px"] / s,
        "fy_px": KINECT_V2["fy_px"] / s,
        "cx_px": (KINECT_V2["cx_px"] - x0 + 0.5) / s - 0.5,
        "cy_px": (KINECT_V2["cy_px"] - y0 + 0.5) / s - 0.5,
    }


def opengl_projection(c: CameraConfig, offset_px: tuple[float, float] = RENDERER_OFFSET_PX) -> list[float]:
    """OpenGL projection (column-major, 16) reproducing the pinhole intrinsics of ``c`` exactly on TinyRenderer's pixel
    grid (its pixel convention is offset by ``offset_px`` from OpenCV's)."""
    w, h, n, f = c.width_px, c.height_px, c.near_m, c.far_m
    cx = c.cx_px + offset_px[0]
    cy = c.cy_px + offset_px[1]
    m = np.array([
        [2.0 * c.fx_px / w, 0.0, 1.0 - 2.0 * cx / w, 0.0],
        [0.0, 2.0 * c.fy_px / h, 2.0 * cy / h - 1.0, 0.0],
        [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return m.T.flatten().tolist()


class SimCamera:
    """Renders `Frame`s of a PyBullet world from a `CameraConfig` pose (table frame).

    ``background_rgb``: colour of the table where nothing is drawn; ``table_extent_m``: (xmin, xmax, ymin, ymax)
    of the table top (z = 0) for the analytic background depth; outside it the background is ``floor_rgb`` at
    ``floor_z_m``.
    """

    def __init__(
        self,
        client: int,
        config: CameraConfig,
        background_rgb: tuple[int, int, int] = (77, 82, 92),
        table_extent_m: tuple[float, float, float, float] = (-10.0, 10.0, -10.0, 10.0),
        floor_rgb: tuple[int, int, int] = (25, 25, 25),
        floor_z_m: float = -0.75,
    ) -> None:
        self.client = client
        self.config = config
        self.rotation_tc = look_at_rotation(config.position_m, config.look_at_m, config.up)
        self.translation_tc_m = -self.rotation_tc @ np.asarray(config.position_m, dtype=float)
        self.view_matrix = self._view_matrix()
        self.projection_matrix = opengl_projection(config)
        self._background_rgb, self._background_depth = self._background(background_rgb, table_extent_m, floor_rgb, floor_z_m)
        bg = np.concatenate([self._background_rgb, np.full(self._background_rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
        self._background_rgba32 = np.ascontiguousarray(bg).view(np.uint32)[:, :, 0]

    # -- geometry -------------------------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3), OpenCV convention."""
        c = self.config
        return np.array([[c.fx_px, 0.0, c.cx_px], [0.0, c.fy_px, c.cy_px], [0.0, 0.0, 1.0]])

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of table-frame points (N, 3) by the configured intrinsics and pose."""
        pc = np.asarray(points_m, dtype=float) @ self.rotation_tc.T + self.translation_tc_m
        uv = pc @ self.K.T
        return uv[:, :2] / uv[:, 2:3]

    def _view_matrix(self) -> list[float]:
        """OpenGL view matrix (column-major, 16): table frame → eye frame (x right, y up, z backwards)."""
        m = np.eye(4)
        m[:3, :3] = self.rotation_tc
        m[:3, 3] = self.translation_tc_m
        gl = np.diag([1.0, -1.0, -1.0, 1.0]) @ m
        return gl.T.flatten().tolist()

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) unit-free ray directions in the table frame, scaled so that camera-z component is 1."""
        c = self.config
        u, v = np.meshgrid(np.arange(c.width_px, dtype=float), np.arange(c.height_px, dtype=float))
        rc = np.stack([(u - c.cx_px) / c.fx_px, (v - c.cy_px) / c.fy_px, np.ones_like(u)], axis=-1)
        return rc @ self.rotation_tc  # R^T · r_c for every pixel

    def _background(self, table_rgb, extent, floor_rgb, floor_z):
        """Background colour (H, W, 3) uint8 and metric depth (H, W) float32 of the (unrendered) table and floor."""
        c = self.config
        centre = np.asarray(c.position_m, dtype=float)
        rays = self.pixel_rays()
        depth = np.full((c.height_px, c.width_px), c.far_m)
        rgb = np.zeros((c.height_px, c.width_px, 3), dtype=np.uint8)
        for z_plane, colour, bounded in ((floor_z, floor_rgb, False), (0.0, table_rgb, True)):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (z_plane - centre[2]) / rays[..., 2]  # t = metric depth along the optical axis
            hit = np.isfinite(t) & (t > c.near_m) & (t < c.far_m)
            if bounded:
                x = centre[0] + t * rays[..., 0]
                y = centre[1] + t * rays[..., 1]
                hit &= (x >= extent[0]) & (x <= extent[1]) & (y >= extent[2]) & (y <= extent[3])
            depth = np.where(hit, t, depth)
            rgb[hit] = colour
        return rgb, depth.astype(np.float32)

    # -- rendering ------------------------------------------------------------------------------------------
    def render(self, timestamp_s: float) -> Frame:
        """One frame: RGB (H, W, 3) uint8 and metric depth (H, W) float32 along the optical axis (m)."""
        c = self.config
        _, _, rgba, zbuf, _ = p.getCameraImage(
            c.width_px, c.height_px, self.view_matrix, self.projection_matrix, shadow=0,
            renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(c.height_px, c.width_px, 4)
        z = np.asarray(zbuf, dtype=np.float32).reshape(c.height_px, c.width_px)
        empty = z >= 1.0
        # fill what the renderer left empty with the table (RGBA as one uint32 per pixel: one masked copy)
        np.copyto(rgba.view(np.uint32)[:, :, 0], self._background_rgba32, where=empty)
        rgb = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        # metric depth along the optical axis from the z-buffer d in [0, 1]: Z = f n / (f - (f - n) d)
        n, f = c.near_m, c.far_m
        depth = z * np.float32(-(f - n))
        depth += np.float32(f)
        np.divide(np.float32(f * n), depth, out=depth)
        np.copyto(depth, self._background_depth, where=empty)
        return Frame(rgb=rgb, depth_m=depth, timestamp_s=float(timestamp_s))


def horizontal_fov_deg(config: CameraConfig) -> float:
    """Horizontal field of view (deg) of a camera config."""
    return math.degrees(2.0 * math.atan(0.5 * config.width_px / config.fx_px))
