"""UR5 kinematics, the one implementation every part uses: DH constants, forward kinematics, TCP pose, geometric
Jacobian, rotation log.

Standard (distal) Denavit–Hartenberg parameters of the UR5 (Universal Robots' published values; CB3 and e-series are
equal): frame i follows frame i-1 by Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i). The mounting (`RobotConfig`) places the DH
base frame 0 in the table frame (translation ``base_position_m``, rotation ``base_yaw_rad`` about table z) and the TCP
(the fiber grip point) at ``tcp_offset_m`` in the flange frame (DH frame 6). The simulated rig writes its URDF from
these constants (`sim_rig.make_urdf`) and clamps the fiber to `UR5Kinematics.tcp_rows` every physics step; the
controllers compute the arm's geometry with the same class, as on a real cell. Pure numpy and floats, no simulator.

Two evaluations of one chain: `UR5Kinematics.frames` multiplies 4×4 numpy matrices (the plain reference, every frame);
`tcp_pose_and_jacobian` / `tcp_rows` multiply the chain column-wise in plain floats (hot path, several times faster for
one pose: numpy's per-call overhead dominates at this size). The tests check the two agree and check both against an
independent DH product and the URDF in PyBullet.
"""

from __future__ import annotations

import math

import numpy as np

from coiler.core.schemas import RobotConfig

#: Standard DH parameters of the UR5: (d_m, a_m, alpha_rad) per joint 1..6.
UR5_DH: tuple[tuple[float, float, float], ...] = (
    (0.089159, 0.0, math.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, math.pi / 2),
    (0.09465, 0.0, -math.pi / 2),
    (0.0823, 0.0, 0.0),
)
N_JOINTS = 6
UR5_D_M = np.array([d for d, _, _ in UR5_DH])
UR5_A_M = np.array([a for _, a, _ in UR5_DH])
UR5_ALPHA_RAD = np.array([al for _, _, al in UR5_DH])
# cos / sin of the twist angles rounded to exact 0 / ±1 (α is a multiple of π/2), as arrays and as plain floats
_CA = np.round(np.cos(UR5_ALPHA_RAD), 15)
_SA = np.round(np.sin(UR5_ALPHA_RAD), 15)
_LINKS_F = tuple((float(ca), float(sa), float(a), float(d)) for ca, sa, a, d in zip(_CA, _SA, UR5_A_M, UR5_D_M))

#: A pose as three rows (r_i0, r_i1, r_i2, t_i) of plain floats: the top of a 4×4 homogeneous transform.
Rows = tuple[tuple[float, float, float, float], tuple[float, float, float, float], tuple[float, float, float, float]]


def mount_transform(base_position_m, base_yaw_rad: float) -> np.ndarray:
    """(4, 4) pose of DH frame 0 in the table frame: translation ``base_position_m`` (3,), yaw about table z (rad)."""
    c, s = math.cos(base_yaw_rad), math.sin(base_yaw_rad)
    x, y, z = (float(v) for v in base_position_m)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])


class UR5Kinematics:
    """Forward kinematics and TCP Jacobian of a UR5 mounted as `RobotConfig` says.

    Poses are 4×4 homogeneous transforms from the named frame to the table frame (metres, radians); joint angles
    q (6,) rad, numpy array or sequence of floats.
    """

    def __init__(self, robot: RobotConfig) -> None:
        self.base_transform = mount_transform(robot.base_position_m, robot.base_yaw_rad)
        """(4, 4) pose of DH frame 0 (the URDF's base_link) in the table frame."""
        self.tcp_offset_m = np.array(robot.tcp_offset_m, dtype=float)
        """(3,) TCP in the flange frame (m)."""
        self._flange_T_tcp = np.eye(4)
        self._flange_T_tcp[:3, 3] = self.tcp_offset_m
        self._tcp = tuple(float(v) for v in self.tcp_offset_m)
        B = self.base_transform
        self._base_cols = tuple(tuple(float(B[r, c]) for r in range(3)) for c in range(4))  # x, y, z axes, origin

    # -- numpy reference ------------------------------------------------------------------------------------
    def frames(self, q) -> list[np.ndarray]:
        """Table-frame transforms of DH frames 0..6 and the TCP (8 entries) for joint angles q (6,) rad."""
        q = np.asarray(q, dtype=float).reshape(N_JOINTS)
        ct, st = np.cos(q), np.sin(q)
        links = np.empty((N_JOINTS, 4, 4))  # all six DH link transforms at once (numpy per-call overhead dominates)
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
        T = self.base_transform
        out = [T]
        for i in range(N_JOINTS):
            T = T @ links[i]
            out.append(T)
        out.append(T @ self._flange_T_tcp)
        return out

    def tcp_pose(self, q) -> np.ndarray:
        """TCP pose (4, 4) in the table frame for joint angles q (6,) rad (the numpy reference chain)."""
        return self.frames(q)[-1]

    def flange_pose(self, q) -> np.ndarray:
        """Flange (DH frame 6) pose (4, 4) in the table frame for joint angles q (6,) rad."""
        return self.frames(q)[-2]

    # -- float hot paths ------------------------------------------------------------------------------------
    def _chain(self, q, axes: list | None, origins: list | None) -> tuple:
        """Flange axes x, y, z and origin o (plain floats) for q; appends each DH frame's z axis and origin (0..5).

        Column-wise over the chain, using the DH link's structure: new x = cθ·x + sθ·y; new y = cα(−sθ·x + cθ·y) +
        sα·z; new z = sα(sθ·x − cθ·y) + cα·z; new o = a·(new x) + d·z + o, unrolled over the three coordinates.
        """
        (x0, x1, x2), (y0, y1, y2), (z0, z1, z2), (o0, o1, o2) = self._base_cols
        if isinstance(q, np.ndarray):
            q = q.tolist()  # plain floats: numpy scalars make the arithmetic below ~2x slower
        for (ca_, sa_, a, d), th in zip(_LINKS_F, q):
            if axes is not None:
                axes.append((z0, z1, z2))
                origins.append((o0, o1, o2))
            ct, st = math.cos(th), math.sin(th)
            nx0, nx1, nx2 = ct * x0 + st * y0, ct * x1 + st * y1, ct * x2 + st * y2
            py0, py1, py2 = ct * y0 - st * x0, ct * y1 - st * x1, ct * y2 - st * x2
            o0, o1, o2 = a * nx0 + d * z0 + o0, a * nx1 + d * z1 + o1, a * nx2 + d * z2 + o2
            y0, y1, y2, z0, z1, z2 = (ca_ * py0 + sa_ * z0, ca_ * py1 + sa_ * z1, ca_ * py2 + sa_ * z2,
                                      ca_ * z0 - sa_ * py0, ca_ * z1 - sa_ * py1, ca_ * z2 - sa_ * py2)  # fmt: skip
            x0, x1, x2 = nx0, nx1, nx2
        return x0, x1, x2, y0, y1, y2, z0, z1, z2, o0, o1, o2

    def tcp_rows(self, q) -> Rows:
        """TCP pose in the table frame as three rows of plain floats (see `Rows`), for joint angles q (6,) rad.

        The fast path for one pose (the rig clamps the fiber to it every physics step); equal to `tcp_pose` to
        rounding.
        """
        x0, x1, x2, y0, y1, y2, z0, z1, z2, o0, o1, o2 = self._chain(q, None, None)
        tx, ty, tz = self._tcp
        return ((x0, y0, z0, o0 + tx * x0 + ty * y0 + tz * z0),
                (x1, y1, z1, o1 + tx * x1 + ty * y1 + tz * z1),
                (x2, y2, z2, o2 + tx * x2 + ty * y2 + tz * z2))  # fmt: skip

    def tcp_pose_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """TCP pose (4, 4) and geometric Jacobian (6, 6) in the table frame from one float pass over the chain.

        [v; ω] = J q̇: v the velocity of the TCP point, ω the angular velocity of the tool, both in table
        coordinates. Column i: [z_{i-1} × (p_tcp − p_{i-1}); z_{i-1}] (revolute joints).
        """
        axes: list = []
        origins: list = []
        x0, x1, x2, y0, y1, y2, z0, z1, z2, o0, o1, o2 = self._chain(q, axes, origins)
        tx, ty, tz = self._tcp
        p0 = o0 + tx * x0 + ty * y0 + tz * z0
        p1 = o1 + tx * x1 + ty * y1 + tz * z1
        p2 = o2 + tx * x2 + ty * y2 + tz * z2
        T = np.array([[x0, y0, z0, p0], [x1, y1, z1, p1], [x2, y2, z2, p2], [0.0, 0.0, 0.0, 1.0]])
        rows = ([], [], [], [], [], [])
        for (a0, a1, a2), oi in zip(axes, origins):
            r0, r1, r2 = p0 - oi[0], p1 - oi[1], p2 - oi[2]
            rows[0].append(a1 * r2 - a2 * r1)
            rows[1].append(a2 * r0 - a0 * r2)
            rows[2].append(a0 * r1 - a1 * r0)
            rows[3].append(a0)
            rows[4].append(a1)
            rows[5].append(a2)
        return T, np.array(rows)

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian (6, 6) of the TCP in the table frame (rows: linear m/s, angular rad/s per rad/s)."""
        return self.tcp_pose_and_jacobian(q)[1]
