"""Scripted gripper motions on the two-arm rig, for benches and tests: a resolved-rate servo setpoint toward a TCP
target (`arm_servo_command`) and a seeded smooth 6-DOF motion of both TCPs about their reset poses (`RigMotion`).

Named after its cell: `RigMotion` keeps two TCPs holding one fiber within its length and above the table;
`arm_servo_command` serves any arm (the Jacobian bench's twist plant uses it for the planar arm too).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from coiler.core.types import JointCommand


def arm_servo_command(arm, q: np.ndarray, target_p: np.ndarray, target_r: np.ndarray, dt: float):
    """A servo setpoint moving the TCP from joint state ``q`` to (target_p, target_r) in one period ``dt``."""
    now = arm.tcp_transform(q)
    err_p = target_p - now[:3, 3]
    r_err = target_r @ now[:3, :3].T
    err_w = 0.5 * np.array([r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]])
    qd = np.linalg.solve(arm.jacobian(q), np.concatenate([err_p, err_w]) / dt)
    return JointCommand(q + qd * dt, qd)



class RigMotion:
    """Seeded smooth 6-DOF motion of both TCPs about their reset poses (table frame).

    Per arm and axis one term A·(sin(2πt/T + φ) − sin φ) (period T 5–12 s, seeded phase and sign; zero at t = 0, so up to
    2A): position offsets with A = ``AMPLITUDE_M`` (x along the span, y out of the fiber's plane, z), and a rotation
    vector with A = ``TWIST_RAD`` about the span (the two tools roll independently: the fiber is twisted) and
    ``TILT_RAD`` about y and z (bends it out of plane), all ramped in over the first second. The gripper-to-gripper
    distance is kept within [0.35, 0.85] of the fiber length (never overstretched: at 0.9 the hanging fiber pulled 4 mm
    out of a clamp, measured), and each TCP at least ``MIN_HEIGHT_M`` above the table.
    """

    AMPLITUDE_M = np.array([0.06, 0.10, 0.08])
    TWIST_RAD = 0.6
    TILT_RAD = np.array([0.25, 0.3])
    MIN_HEIGHT_M = 0.12

    def __init__(self, rng: np.random.Generator, starts_m, rotations, length_m: float) -> None:
        self.starts = [np.asarray(s, float) for s in starts_m]
        self.rots = [np.asarray(r, float) for r in rotations]
        self.length = float(length_m)
        self.periods = rng.uniform(5.0, 12.0, size=(2, 6))
        self.phases = rng.uniform(0.0, 2 * np.pi, size=(2, 6))
        self.signs = rng.choice([-1.0, 1.0], size=(2, 6))

    def targets(self, t_s: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """Both TCP targets (position (3,), rotation (3, 3)) at time t_s."""
        ramp = min(1.0, t_s) ** 2 * (3.0 - 2.0 * min(1.0, t_s))
        w = ramp * self.signs * (np.sin(2 * np.pi * t_s / self.periods + self.phases) - np.sin(self.phases))
        pos = [s + w[i, :3] * self.AMPLITUDE_M for i, s in enumerate(self.starts)]
        chord = pos[1] - pos[0]
        dist = float(np.linalg.norm(chord))
        want = float(np.clip(dist, 0.35 * self.length, 0.85 * self.length))
        if want != dist:
            mid, e = 0.5 * (pos[0] + pos[1]), chord / dist
            pos = [mid - 0.5 * want * e, mid + 0.5 * want * e]
        out = []
        for i, p in enumerate(pos):
            p[2] = max(p[2], self.MIN_HEIGHT_M)
            rotvec = np.array([self.TWIST_RAD * w[i, 3], self.TILT_RAD[0] * w[i, 4], self.TILT_RAD[1] * w[i, 5]])
            out.append((p, Rotation.from_rotvec(rotvec).as_matrix() @ self.rots[i]))
        return out
