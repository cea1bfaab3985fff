"""UR5 forward kinematics and the TCP's geometric Jacobian, in the table frame.

Standard (distal) Denavit–Hartenberg parameters of the UR5 (Universal Robots' published values):
frame i follows frame i-1 by Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i). The mounting (`RobotConfig`) places the DH
base frame 0 in the table frame (translation `base_position_m`, rotation `base_yaw_rad` about table z) and the
TCP (the fiber grip point) at `tcp_offset_m` in the flange frame 6.

Pure numpy, no simulator: the controllers compute the arm's geometry themselves, as on a real cell.
"""

from __future__ import annotations

import math

import numpy as np

from coiler.core.schemas import RobotConfig

#: UR5 standard DH parameters (m, rad), joints 1..6.
UR5_D_M = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
UR5_A_M = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
UR5_ALPHA_RAD = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])
_CA = np.round(np.cos(UR5_ALPHA_RAD), 15)  # exact 0 / ±1
_SA = np.round(np.sin(UR5_ALPHA_RAD), 15)
_CA_F, _SA_F = [float(v) for v in _CA], [float(v) for v in _SA]
_A_F, _D_F = [float(v) for v in UR5_A_M], [float(v) for v in UR5_D_M]


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Homogeneous transform (4, 4) of one standard DH link."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


class UR5Kinematics:
    """Forward kinematics and Jacobian of a UR5 mounted as `RobotConfig` says.

    All poses are 4×4 homogeneous transforms from the given frame to the table frame (metres, radians).
    """

    def __init__(self, robot: RobotConfig) -> None:
        c, s = math.cos(robot.base_yaw_rad), math.sin(robot.base_yaw_rad)
        self._table_T_base = np.array(
            [[c, -s, 0.0, robot.base_position_m[0]], [s, c, 0.0, robot.base_position_m[1]], [0.0, 0.0, 1.0, robot.base_position_m[2]], [0.0, 0.0, 0.0, 1.0]]
        )
        self._flange_T_tcp = np.eye(4)
        self._flange_T_tcp[:3, 3] = robot.tcp_offset_m
        self._tcp = tuple(float(v) for v in robot.tcp_offset_m)

    def frames(self, q: np.ndarray) -> list[np.ndarray]:
        """Table-frame transforms of DH frames 0..6 and the TCP (8 entries) for joint angles q (6,) rad."""
        q = np.asarray(q, dtype=float).reshape(6)
        ct, st = np.cos(q), np.sin(q)
        links = np.empty((6, 4, 4))  # all six DH link transforms at once (numpy per-call overhead dominates here)
        links[:, 0, 0] = ct
        links[:, 0, 1] = -st * _CA
        links[:, 0, 2] = st * _SA
        links[:, 0, 3] = UR5_A_M * ct
        links[:, 1, 0] = st
        links[:, 1, 1] = ct * _CA
        links[:, 1, 2] = -ct * _SA
        links[:, 1, 3] = UR5_A_M * st
        links[:, 2, 0] = 0.0
        links[:, 2, 1] = _SA
        links[:, 2, 2] = _CA
        links[:, 2, 3] = UR5_D_M
        links[:, 3] = (0.0, 0.0, 0.0, 1.0)
        T = self._table_T_base
        out = [T]
        for i in range(6):
            T = T @ links[i]
            out.append(T)
        out.append(T @ self._flange_T_tcp)
        return out

    def tcp_pose(self, q: np.ndarray) -> np.ndarray:
        """TCP pose (4, 4) in the table frame for joint angles q (6,) rad."""
        return self.frames(q)[-1]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, 6) of the TCP in the table frame: [v; ω] = J q̇ (see `tcp_pose_and_jacobian`).

        v is the velocity of the TCP point, ω the angular velocity of the tool, both in table coordinates.
        Column i: [z_{i-1} × (p_tcp − p_{i-1}); z_{i-1}] (revolute joints).
        """
        return self.tcp_pose_and_jacobian(q)[1]

    def tcp_pose_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both `tcp_pose` (4, 4) and `jacobian` (6, 6) from one pass over the chain.

        Hot path (servo rate): the chain is multiplied column-wise in plain floats, using the DH link's structure
        (new x = cθ·x + sθ·y; new y = cα(−sθ·x + cθ·y) + sα·z; new z = sα(sθ·x − cθ·y) + cα·z; new o = a·(new x) +
        d·z + o), unrolled over the three coordinates: several times faster than numpy on 4×4 matrices. `frames` is
        the plain reference (the tests check the two agree).
        """
        B = self._table_T_base
        x0, x1, x2 = float(B[0, 0]), float(B[1, 0]), float(B[2, 0])
        y0, y1, y2 = float(B[0, 1]), float(B[1, 1]), float(B[2, 1])
        z0, z1, z2 = float(B[0, 2]), float(B[1, 2]), float(B[2, 2])
        o0, o1, o2 = float(B[0, 3]), float(B[1, 3]), float(B[2, 3])
        axes = [(z0, z1, z2)]
        origins = [(o0, o1, o2)]
        for i, th in enumerate(q.tolist() if isinstance(q, np.ndarray) else q):
            ct, st = math.cos(th), math.sin(th)
            ca_, sa_, a, d = _CA_F[i], _SA_F[i], _A_F[i], _D_F[i]
            nx0, nx1, nx2 = ct * x0 + st * y0, ct * x1 + st * y1, ct * x2 + st * y2
            py0, py1, py2 = ct * y0 - st * x0, ct * y1 - st * x1, ct * y2 - st * x2
            o0, o1, o2 = a * nx0 + d * z0 + o0, a * nx1 + d * z1 + o1, a * nx2 + d * z2 + o2
            y0, y1, y2, z0, z1, z2 = (ca_ * py0 + sa_ * z0, ca_ * py1 + sa_ * z1, ca_ * py2 + sa_ * z2,
                                      ca_ * z0 - sa_ * py0, ca_ * z1 - sa_ * py1, ca_ * z2 - sa_ * py2)  # fmt: skip
            x0, x1, x2 = nx0, nx1, nx2
            axes.append((z0, z1, z2))
            origins.append((o0, o1, o2))
        tx, ty, tz = self._tcp
        p0 = o0 + tx * x0 + ty * y0 + tz * z0
        p1 = o1 + tx * x1 + ty * y1 + tz * z1
        p2 = o2 + tx * x2 + ty * y2 + tz * z2
        T = np.array([[x0, y0, z0, p0], [x1, y1, z1, p1], [x2, y2, z2, p2], [0.0, 0.0, 0.0, 1.0]])
        rows = ([], [], [], [], [], [])
        for i in range(6):
            a0, a1, a2 = axes[i]
            oi = origins[i]
            r0, r1, r2 = p0 - oi[0], p1 - oi[1], p2 - oi[2]
            rows[0].append(a1 * r2 - a2 * r1)
            rows[1].append(a2 * r0 - a0 * r2)
            rows[2].append(a0 * r1 - a1 * r0)
            rows[3].append(a0)
            rows[4].append(a1)
            rows[5].append(a2)
        J = np.array(rows)
        return T, J


def rotation_error(R: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) taking R to R_des, in the table frame (log map of R_des Rᵀ), rad."""
    Re = R_des @ R.T
    cos_t = np.clip((np.trace(Re) - 1.0) / 2.0, -1.0, 1.0)
    theta = math.acos(cos_t)
    axis = np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]])
    if theta < 1e-9:
        return 0.5 * axis
    if math.pi - theta < 1e-6:
        # Near 180°: the axis from the symmetric part (diagonal of (Re + I) / 2).
        M = (Re + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(M)))
        v = M[:, k] / math.sqrt(max(M[k, k], 1e-12))
        return theta * v / np.linalg.norm(v)
    return theta / (2.0 * math.sin(theta)) * axis
