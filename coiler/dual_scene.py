"""A synthetic, rendered two-arm scene for the multi-view perception bench and tests (until the dual rig exists).

The fiber's markers (red 8 mm beads) lie at equal arc length along a known 3D curve between two gripper TCPs — a
hanging arc whose sag is solved so that the curve has the fiber's length, optionally bent sideways and with a coil
turn (a loop out of the gripper-to-gripper plane). Thin grey capsules join the beads (the fiber), a box around each
TCP is the gripper (it hides the end bead, as a real gripper does) and two boxes per arm (forearm, upper arm) reach
from each gripper to its shoulder, occluding the fiber from one view or both. Rendered by `sim_rig.camera.SimCamera`
(PyBullet TinyRenderer, DIRECT) from each `CameraConfig`; visual shapes only, no physics.

Named after its cell: it renders the two-arm cell's geometry (a fiber hanging between two grippers, the arms that
occlude it) for the two-view sensor's synthetic checks.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from coiler.core.geometry import matrix_quat, min_rotation
from coiler.core.schemas import CameraConfig
from coiler.core.types import Frame
from coiler.sim_board import place_board
from perception.config import CalibrationConfig
from sim_rig.camera import SimCamera

BEAD_RGBA = (1.0, 0.0, 0.0, 1.0)
FIBER_RGBA = (0.85, 0.85, 0.8, 1.0)
ARM_RGBA = (0.62, 0.64, 0.68, 1.0)
GRIPPER_RGBA = (0.25, 0.25, 0.28, 1.0)
_Z = np.array([0.0, 0.0, 1.0])


def equal_arc(points_m: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) points at equal arc length along a dense polyline (M, 3), first and last included."""
    seg = np.linalg.norm(np.diff(points_m, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(targets, s, points_m[:, i]) for i in range(3)])


def _curve(g0, g1, sag_m, lateral_m, loop_radius_m, loop_tilt_rad, samples):
    u = np.linspace(0.0, 1.0, samples)[:, None]
    chord = g1 - g0
    e_c = chord / np.linalg.norm(chord)
    e_l = np.cross(_Z, e_c)
    e_l /= max(np.linalg.norm(e_l), 1e-12)
    bump = np.sin(np.pi * u)
    pts = g0 + u * chord - sag_m * bump * _Z + lateral_m * bump * e_l
    if loop_radius_m > 0:
        h = 0.2
        w = np.clip((u - 0.5 + h) / (2 * h), 0.0, 1.0)
        phi = 2 * np.pi * w * w * (3 - 2 * w)
        normal = math.cos(loop_tilt_rad) * _Z + math.sin(loop_tilt_rad) * e_l
        pts = pts + loop_radius_m * (-np.sin(phi) * e_c + (1 - np.cos(phi)) * normal)
    return pts


def fiber_markers(g0_m, g1_m, length_m: float, n: int, lateral_m: float = 0.0, loop_radius_m: float = 0.0,
                  loop_tilt_rad: float = 0.0, samples: int = 600, shrink_to_fit: bool = False) -> np.ndarray:
    """(n, 3) marker centres from g0 to g1 on a curve of arc length `length_m` (the sag is solved by bisection).

    The curve: chord + sag·sin(πu)·(−z) + lateral·sin(πu)·(horizontal normal) + an optional coil turn of radius
    loop_radius_m around the middle, in the plane of the chord and a normal tilted loop_tilt_rad from +z toward the
    horizontal normal. Raises ValueError if the curve is already longer than the fiber without sag — unless
    shrink_to_fit, which scales the bend and the coil turn down (continuously in the grippers' positions) until 3 % of
    the length is left to sag.
    """
    g0, g1 = np.asarray(g0_m, float), np.asarray(g1_m, float)

    def length(sag, scale=1.0):
        pts = _curve(g0, g1, sag, scale * lateral_m, scale * loop_radius_m, loop_tilt_rad, samples)
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))

    if shrink_to_fit and length(0.0) > 0.97 * length_m:
        lo, hi = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if length(0.0, mid) < 0.97 * length_m else (lo, mid)
        lateral_m, loop_radius_m = lo * lateral_m, lo * loop_radius_m

    if length(0.0) > length_m:
        raise ValueError(f"fiber curve: {length(0.0):.3f} m without sag > the fiber length {length_m} m")
    lo, hi = 0.0, length_m
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if length(mid) < length_m else (lo, mid)
    return equal_arc(_curve(g0, g1, 0.5 * (lo + hi), lateral_m, loop_radius_m, loop_tilt_rad, samples), n)


def _quat_z_to(d: np.ndarray) -> list[float]:
    """Quaternion (x, y, z, w) rotating +z onto direction d (a half turn about x when d points down)."""
    turn = min_rotation(_Z, d / max(np.linalg.norm(d), 1e-12))
    return [1.0, 0.0, 0.0, 0.0] if turn is None else matrix_quat(turn).tolist()


class DualScene:
    """A PyBullet DIRECT world with the fiber's beads and capsules, two grippers, two two-link arms and V cameras."""

    FOREARM_M = 0.40  # wrist → elbow (UR5: 0.39 m)
    UPPER_ARM_M = 0.43  # elbow → shoulder (UR5: 0.425 m)

    def __init__(self, cameras: dict[str, CameraConfig] | list[CameraConfig], n_markers: int, bead_diameter_m: float = 0.008,
                 fiber_diameter_m: float = 0.002, arms: bool = True) -> None:
        self.client = p.connect(p.DIRECT)
        cfgs = list(cameras.values()) if isinstance(cameras, dict) else list(cameras)
        self.cameras = [SimCamera(self.client, c, table_extent_m=(-1.5, 1.5, -1.5, 1.5)) for c in cfgs]
        self.n = n_markers
        c = self.client
        bead = p.createVisualShape(p.GEOM_SPHERE, radius=0.5 * bead_diameter_m, rgbaColor=list(BEAD_RGBA), physicsClientId=c)
        self.beads = [p.createMultiBody(0, -1, bead, [0, 0, -1], physicsClientId=c) for _ in range(n_markers)]
        self._fiber_r = 0.5 * fiber_diameter_m
        self.links: list[int] = []
        self._link_len: float | None = None
        gr = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.022, 0.022, 0.035], rgbaColor=list(GRIPPER_RGBA), physicsClientId=c)
        self.grippers = [p.createMultiBody(0, -1, gr, [0, 0, -1], physicsClientId=c) for _ in range(2)]
        #: shoulders of the two arms (table frame, m): the bases stand behind the fiber (+y), left and right, facing each other
        self.shoulders_m = np.array([[-0.30, 0.85, 0.45], [0.30, 0.85, 0.45]])
        self.arm_links = [[self._arm_body(self.FOREARM_M, 0.03), self._arm_body(self.UPPER_ARM_M, 0.04)] for _ in range(2)] if arms else []

    def close(self) -> None:
        p.disconnect(self.client)

    def _arm_body(self, length_m: float, half_width_m: float) -> int:
        vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[half_width_m, half_width_m, 0.5 * length_m], rgbaColor=list(ARM_RGBA),
                                 physicsClientId=self.client)
        return p.createMultiBody(0, -1, vs, [0, 0, -5], physicsClientId=self.client)

    @staticmethod
    def elbow(wrist_m: np.ndarray, shoulder_m: np.ndarray, fore_m: float, upper_m: float, hint: np.ndarray) -> np.ndarray:
        """The elbow of a two-link arm from wrist to shoulder (link lengths fore_m, upper_m), bent toward `hint`."""
        d_vec = shoulder_m - wrist_m
        d = float(np.clip(np.linalg.norm(d_vec), 1e-6, 0.999 * (fore_m + upper_m)))
        e = d_vec / max(np.linalg.norm(d_vec), 1e-12)
        a = (fore_m**2 - upper_m**2 + d**2) / (2 * d)
        h = math.sqrt(max(fore_m**2 - a**2, 0.0))
        perp = np.asarray(hint, float) - np.dot(hint, e) * e
        perp /= max(np.linalg.norm(perp), 1e-12)
        return wrist_m + a * e + h * perp

    def set_state(self, markers_m: np.ndarray, grippers_m: np.ndarray, elbow_hints: np.ndarray | None = None) -> None:
        """Place the beads (N, 3), the fiber capsules between them, the grippers (2, 3) and, with arms, each arm's
        forearm (wrist above the gripper → elbow) and upper arm (elbow → shoulder), the elbow bent toward elbow_hints[i]."""
        c = self.client
        markers_m = np.asarray(markers_m, float)
        for b, x in zip(self.beads, markers_m):
            p.resetBasePositionAndOrientation(b, list(x), [0, 0, 0, 1], physicsClientId=c)
        spacing = float(np.mean(np.linalg.norm(np.diff(markers_m, axis=0), axis=1)))
        if self._link_len is None or abs(spacing - self._link_len) > 1e-4:
            for body in self.links:
                p.removeBody(body, physicsClientId=c)
            vs = p.createVisualShape(p.GEOM_CAPSULE, radius=self._fiber_r, length=spacing, rgbaColor=list(FIBER_RGBA), physicsClientId=c)
            self.links = [p.createMultiBody(0, -1, vs, [0, 0, -1], physicsClientId=c) for _ in range(self.n - 1)]
            self._link_len = spacing
        for k, body in enumerate(self.links):
            a, b = markers_m[k], markers_m[k + 1]
            p.resetBasePositionAndOrientation(body, list(0.5 * (a + b)), _quat_z_to(b - a), physicsClientId=c)
        grippers_m = np.asarray(grippers_m, float)
        for body, g in zip(self.grippers, grippers_m):
            p.resetBasePositionAndOrientation(body, list(g + [0.0, 0.0, 0.03]), [0, 0, 0, 1], physicsClientId=c)
        if self.arm_links and elbow_hints is not None:
            for i, (fore, upper) in enumerate(self.arm_links):
                wrist = grippers_m[i] + [0.0, 0.0, 0.065]
                shoulder = self.shoulders_m[i]
                elbow = self.elbow(wrist, shoulder, self.FOREARM_M, self.UPPER_ARM_M, np.asarray(elbow_hints[i], float))
                for body, a, b in ((fore, wrist, elbow), (upper, elbow, shoulder)):
                    p.resetBasePositionAndOrientation(body, list(0.5 * (a + b)), _quat_z_to(b - a), physicsClientId=c)

    def render(self, timestamp_s: float = 0.0) -> list[Frame]:
        """One frame per camera (RGB + depth; the multi-view sensor reads the colour only)."""
        return [cam.render(timestamp_s) for cam in self.cameras]

    def board_images(self, calibration: CalibrationConfig) -> list[list[np.ndarray]]:
        """Per camera, one RGB image per board placement (the fiber and arms moved out of the way meanwhile)."""
        hidden = [b for b in self.beads + self.links + self.grippers + [x for pair in self.arm_links for x in pair]]
        saved = [p.getBasePositionAndOrientation(b, physicsClientId=self.client) for b in hidden]
        for b in hidden:
            p.resetBasePositionAndOrientation(b, [0, 0, -5], [0, 0, 0, 1], physicsClientId=self.client)
        out: list[list[np.ndarray]] = [[] for _ in self.cameras]
        try:
            for placement in calibration.placements:
                board = place_board(self.client, calibration.board, placement)
                for v, cam in enumerate(self.cameras):
                    out[v].append(cam.render(0.0).rgb)
                board.remove()
        finally:
            for b, (pos, orn) in zip(hidden, saved):
                p.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=self.client)
        return out
