"""Static parts of the simulated cell: the table and the clip, and the initial fiber layout on the table.

The table is a collision plane z = 0 with no visual shape (the camera draws it as background, see
`sim_rig.camera`). The clip is a small dark block just *behind* the fiber's fixed end
(opposite the fiber's leaving direction, ending 6 mm behind the clamp point), so it holds the end visually
without hiding the first marker bead, which is centred exactly on the clamp point (arc length 0). Physically the clamp is the fiber's fixed multibody base
(`FiberChain(..., fixed_start=True)`): position and tangent held.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from coiler.core.errors import CoilerError
from coiler.core.reel import CLIP_GAP_M, CLIP_SIZE_M
from sim_rig.config import RigConfig

CLIP_RGBA = (0.08, 0.08, 0.08, 1.0)
# CLIP_SIZE_M (along the fiber, across, height) and CLIP_GAP_M (the block ends this far behind the clamp point, clear
# of the first marker bead centred on it) live in the core: a task checks a reel against the clip without the simulator.


def add_table(client: int, cfg: RigConfig) -> int:
    """The table top as a static collision plane z = 0 (no visual); returns its body id.

    A plane rather than a box: capsule-plane contacts are cheaper than capsule-box ones (measured with the 0.6 m
    fiber at 240 Hz: 1.15 vs 1.42 ms CPU per physics step, same fiber state to 3 µm). The table's extent
    (``table_size_m``) only bounds the camera's background; the fiber cannot fall off an edge.
    """
    col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    body = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=-1, basePosition=[0.0, 0.0, 0.0],
                             physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=cfg.table_friction, restitution=0.0, physicsClientId=client)
    # a body without a visual shape is drawn with its collision shape: make it invisible (TinyRenderer skips alpha 0)
    p.changeVisualShape(body, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0], physicsClientId=client)
    return body


def table_extent_m(cfg: RigConfig) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) of the table top in the table frame."""
    cx, cy = cfg.table_center_m
    hx, hy = 0.5 * cfg.table_size_m[0], 0.5 * cfg.table_size_m[1]
    return (cx - hx, cx + hx, cy - hy, cy + hy)


def add_clip(client: int, cfg: RigConfig) -> int:
    """The clip's visual block (no collision) behind the fixed end; returns its body id."""
    lx, ly, lz = CLIP_SIZE_M
    yaw = cfg.clip_yaw_rad
    back = np.array([math.cos(yaw), math.sin(yaw)]) * (-0.5 * lx - CLIP_GAP_M)
    centre = [cfg.clip_position_m[0] + back[0], cfg.clip_position_m[1] + back[1], 0.5 * lz]
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.5 * lx, 0.5 * ly, 0.5 * lz], rgbaColor=list(CLIP_RGBA), physicsClientId=client)
    return p.createMultiBody(0.0, -1, vis, basePosition=centre, baseOrientation=p.getQuaternionFromEuler((0, 0, yaw)), physicsClientId=client)


def arc_points(length_m: float, curvature_1_m: float, heading_rad: float = 0.0, n_points: int = 400) -> np.ndarray:
    """(n_points, 2) points of a constant-curvature arc of ``length_m`` from the origin along ``heading_rad`` (0: straight)."""
    s = np.linspace(0.0, length_m, n_points)
    h0, k = heading_rad, curvature_1_m
    if abs(k) < 1e-9:
        return np.column_stack([s * math.cos(h0), s * math.sin(h0)])
    return np.column_stack([(np.sin(h0 + k * s) - math.sin(h0)) / k, -(np.cos(h0 + k * s) - math.cos(h0)) / k])


def arc_layout(cfg: RigConfig, length_m: float, fiber_radius_m: float, n_points: int = 400) -> np.ndarray:
    """(n_points, 3) polyline of the fiber resting on the table (z = fiber radius), leaving the clip along its heading.

    The curve has the constant signed curvature ``cfg.initial_layout.curvature_1_m`` (0: straight).
    """
    xy = arc_points(length_m, cfg.initial_layout.curvature_1_m, cfg.clip_yaw_rad, n_points) + np.asarray(cfg.clip_position_m)
    return np.column_stack([xy, np.full(n_points, fiber_radius_m)])


def polyline_layout(points_m: np.ndarray, length_m: float, fiber_radius_m: float) -> np.ndarray:
    """A user polyline (K, 2) or (K, 3), table frame, clip end first, as (K', 3) resting on the table.

    2D points get z = fiber radius. A polyline longer than the fiber is cut at the fiber length; a shorter one is
    returned as is (the fiber rejects it with a one-line error).
    """
    pts = np.asarray(points_m, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] < 2:
        raise CoilerError(f"initial fiber layout: expected a (K>=2, 2 or 3) array of points, got shape {pts.shape}")
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.full(len(pts), fiber_radius_m)])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    if cum[-1] <= length_m:
        return pts
    k = int(np.searchsorted(cum, length_m))  # first index with cum >= length
    frac = (length_m - cum[k - 1]) / max(seg[k - 1], 1e-12)
    end = pts[k - 1] + frac * (pts[k] - pts[k - 1])
    return np.vstack([pts[:k], end[None, :]])
