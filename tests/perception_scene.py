"""A minimal PyBullet scene for the perception tests: table, red 8 mm beads, an occluding box, an overhead camera.

The camera renders through TinyRenderer with the projection matrix built from (fx, fy, cx, cy) the usual
OpenGL way with the principal point shifted by the renderer's measured sampling offset (0, +1) px, as
sim_rig/camera.py does, so images obey the OpenCV convention; the true pose is `CameraPose.from_look_at`.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from coiler.core.schemas import CameraConfig
from perception.calibration import CalibrationResult
from perception.camera_model import CameraPose, Intrinsics
from sim_rig.camera import RENDERER_OFFSET_PX, opengl_projection

#: Kinect-v2-like intrinsics scaled to 640×480 (as the rig's camera), 1.2 m above the table
TEST_CAMERA = CameraConfig(
    width_px=640, height_px=480, fx_px=480.61, fy_px=480.61, cx_px=319.5, cy_px=239.5,
    position_m=(0.47, 0.02, 1.20), look_at_m=(0.45, 0.0, 0.0), up=(1.0, 0.0, 0.0),
)
BEAD_RADIUS_M = 0.004
#: bead centres sit on the fiber centre line, a fiber radius above the table (sim_rig/fiber.py)
BEAD_Z_M = 0.0005


def true_calibration(cam: CameraConfig = TEST_CAMERA, pixel_offset=(0.0, 0.0)) -> CalibrationResult:
    """The exact camera (what a perfect calibration would give)."""
    return CalibrationResult(CameraPose.from_look_at(cam.position_m, cam.look_at_m, cam.up), Intrinsics.from_camera_config(cam, pixel_offset), 0.0, 0)


class Scene:
    """A pybullet DIRECT client with an optional table; add beads / boxes, render RGB + metric depth."""

    def __init__(self, cam: CameraConfig = TEST_CAMERA, table: bool = True, offset_px=RENDERER_OFFSET_PX) -> None:
        self.cam = cam
        self.client = p.connect(p.DIRECT)
        self.beads: list[int] = []
        if table:
            vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[1.2, 1.0, 0.01], rgbaColor=[0.55, 0.47, 0.38, 1], physicsClientId=self.client)
            p.createMultiBody(0, -1, vs, [0.45, 0.0, -0.01], physicsClientId=self.client)
        self._view = p.computeViewMatrix(cam.position_m, cam.look_at_m, cam.up, physicsClientId=self.client)
        self._proj = opengl_projection(cam, offset_px)

    def close(self) -> None:
        p.disconnect(self.client)

    def add_beads(self, centres_m: np.ndarray, rgba=(1.0, 0.0, 0.0, 1.0)) -> None:
        for c in np.asarray(centres_m):
            vs = p.createVisualShape(p.GEOM_SPHERE, radius=BEAD_RADIUS_M, rgbaColor=list(rgba), physicsClientId=self.client)
            self.beads.append(p.createMultiBody(0, -1, vs, list(c), physicsClientId=self.client))

    def move_beads(self, centres_m: np.ndarray) -> None:
        for b, c in zip(self.beads, np.asarray(centres_m)):
            p.resetBasePositionAndOrientation(b, list(c), [0, 0, 0, 1], physicsClientId=self.client)

    def add_box(self, centre_m, half_extents_m, rgba=(0.6, 0.6, 0.62, 1.0)) -> int:
        vs = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half_extents_m), rgbaColor=list(rgba), physicsClientId=self.client)
        return p.createMultiBody(0, -1, vs, list(centre_m), physicsClientId=self.client)

    def remove(self, body: int) -> None:
        p.removeBody(body, physicsClientId=self.client)

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and metric depth (H, W) float32 along the optical axis."""
        cam = self.cam
        _, _, rgba, zbuf, _ = p.getCameraImage(
            cam.width_px, cam.height_px, self._view, self._proj, renderer=p.ER_TINY_RENDERER, physicsClientId=self.client
        )
        rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (cam.height_px, cam.width_px, 4))[:, :, :3].copy()
        z = np.reshape(np.asarray(zbuf, dtype=np.float64), (cam.height_px, cam.width_px))
        n, f = cam.near_m, cam.far_m
        depth = (f * n / (f - (f - n) * z)).astype(np.float32)
        return rgb, depth


def fiber_chain(n: int, spacing_m: float, angles_rad, clip=(0.0, 0.0)) -> np.ndarray:
    """(n, 2) marker positions: a chain from the clip whose k-th link (length spacing_m) points along angles_rad[k]."""
    angles = np.broadcast_to(np.asarray(angles_rad, dtype=np.float64), (n - 1,))
    steps = spacing_m * np.column_stack([np.cos(angles), np.sin(angles)])
    return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]) + np.asarray(clip, dtype=np.float64)


def wavy_fiber(n: int, spacing_m: float, amplitude_rad: float, phase_rad: float, clip=(0.0, 0.0)) -> np.ndarray:
    """A gently bent fiber: link angles amplitude·sin(2πk/(n−1) + phase)."""
    k = np.arange(n - 1)
    return fiber_chain(n, spacing_m, amplitude_rad * np.sin(2 * np.pi * k / (n - 1) + phase_rad), clip)
