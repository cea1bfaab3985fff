"""Rotations and frames, one set for the whole project: rotation vectors, quaternions (x, y, z, w), yaw, frames.

Conventions: rotation matrices R (3, 3) map a frame's coordinates into the table frame (columns = the frame's axes);
quaternions are (x, y, z, w); a rotation vector is axis · angle (rad). Hand formulas in numpy and plain floats, not
`scipy.spatial.transform.Rotation`: they run in the loop's hot paths (per servo step and per tick), where a scipy
call costs 1.4–20 times as much (matrix → quaternion the most), and their rounding is what the stored closed-loop
traces were made with.
tests/test_geometry.py checks each against scipy, round trips and known rotations. Where speed and rounding do not
matter (data collection, benches, tests), scipy's Rotation is used directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def skew(v: Sequence[float]) -> np.ndarray:
    """(3, 3) cross-product matrix [v]ₓ of v (3,): [v]ₓ w = v × w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotvec_matrix(rv: Sequence[float]) -> np.ndarray:
    """(3, 3) rotation of a rotation vector (axis · angle, rad): Rodrigues' formula."""
    rv = np.asarray(rv, float)
    theta = float(np.linalg.norm(rv))
    if theta < 1e-12:
        return np.eye(3)
    K = skew(rv / theta)
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis · angle, rad) (3,) of a rotation matrix R (3, 3): the log map of SO(3), angle in [0, π]."""
    cos_t = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = math.acos(cos_t)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-9:
        return 0.5 * axis
    if math.pi - theta < 1e-6:
        # Near 180° the skew part vanishes: the axis from the symmetric part (the largest column of (R + I) / 2).
        M = (R + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(M)))
        v = M[:, k] / math.sqrt(max(M[k, k], 1e-12))
        return theta * v / np.linalg.norm(v)
    return theta / (2.0 * math.sin(theta)) * axis


def rotation_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) taking R to R_des, in the frame both are given in (log map of R_des Rᵀ), rad."""
    return rotation_log(R_des @ R.T)


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (deg) of the relative rotation between two rotation matrices."""
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) unit quaternions (x, y, z, w) (not normalised here)."""
    x, y, z, w = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)), axis=-1),
            np.stack((2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)), axis=-1),
            np.stack((2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)), axis=-1),
        ),
        axis=-2,
    )


def matrix_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) (4,) of a rotation matrix R (3, 3), w ≥ 0 (Shepperd's method: the largest of
    w², x², y², z² is computed first, so it is well conditioned everywhere)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([tr, m[0, 0], m[1, 1], m[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = k - 1
        j, l = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[l, l])
        q = [0.0, 0.0, 0.0, (m[l, j] - m[j, l]) / s]
        q[i], q[j], q[l] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[l, i] + m[i, l]) / s
    out = np.array(q)
    return -out if out[3] < 0 else out


def rows_quat(m) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of the rotation part of a 3×4 row-list transform, in plain floats (Shepperd's
    method, branch on the trace's sign; the sign of w is not fixed). For the rig's per-servo-step pose, where numpy's
    per-call overhead would dominate."""
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    elif m[1][1] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_angle(q1: Sequence[float], q2: Sequence[float]) -> float:
    """Rotation angle (rad) between two unit quaternions (x, y, z, w); atan2 form, exact near 0 (arccos is not)."""
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    # q_rel = conj(q1) * q2
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
    v = np.array([w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2, w1 * y2 + x1 * z2 - y1 * w2 - z1 * x2, w1 * z2 - x1 * y2 + y1 * x2 - z1 * w2])
    return float(2.0 * np.arctan2(np.linalg.norm(v), abs(w)))


def yaw_quat(yaw: np.ndarray | float) -> np.ndarray:
    """Quaternions (x, y, z, w) (…, 4) of rotations by ``yaw`` (rad) about table z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    q = np.zeros(yaw.shape + (4,))
    q[..., 2] = np.sin(yaw / 2)
    q[..., 3] = np.cos(yaw / 2)
    return q


def quat_yaw(q: Sequence[float]) -> float:
    """Yaw about table z of the x axis of the rotation ``q`` (x, y, z, w)."""
    x, y, z, w = (float(c) for c in q)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y ** 2 + z ** 2)))


def yaw_of(R: np.ndarray) -> float:
    """Heading (rad) of a frame's x axis in the table plane: atan2(R₁₀, R₀₀) (R (3, 3) or a (4, 4) pose)."""
    return math.atan2(R[1, 0], R[0, 0])


def min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """The smallest rotation (3, 3) taking unit vector a to unit vector b (parallel transport: no twist about them);
    None when they are opposite (no unique smallest rotation)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:
        return None
    vx = skew(v)
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def frame_with_z(z: np.ndarray) -> np.ndarray:
    """A rotation matrix whose third column is unit ``z``; x is horizontal when z is not vertical."""
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack((x, y, z), axis=1)


def look_at_rotation(position_m, look_at_m, up) -> np.ndarray:
    """R (3, 3), rows = camera x (right), y (down), z (optical axis) in the table frame; image-up along ``up``."""
    c = np.asarray(position_m, dtype=float)
    z = np.asarray(look_at_m, dtype=float) - c
    z /= np.linalg.norm(z)
    u = np.asarray(up, dtype=float)
    y = -(u - u.dot(z) * z)
    n = np.linalg.norm(y)
    if n < 1e-9:
        raise ValueError("camera 'up' is parallel to the optical axis")
    y /= n
    x = np.cross(y, z)
    return np.stack([x, y, z])
