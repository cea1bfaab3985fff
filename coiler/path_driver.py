"""Drive the rig's gripper through planar waypoints (x, y, yaw) with a saturated pose P-controller at 10 Hz.

Used offline to make feasible task targets (`coiler make-task`) and by data collection; it goes through the same
motion generator (twist → Ruckig joint commands) as the loop. The TCP pose comes from the arm's kinematics.
"""

from __future__ import annotations

import math

import numpy as np

from coiler.core.errors import ConfigError
from coiler.core.geometry import yaw_of
from coiler.core.interfaces import MotionGenerator, Rig
from coiler.servo import stream_twist


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class PathDriver:
    """tick_hz control of the TCP toward waypoints; ``speed_m_s`` / ``rate_rad_s`` cap the twist.

    tick_hz: the loop's tick rate (configs/loop.yaml), so a path is driven as the loop would drive it; it must divide
    servo_hz (a tick streams a whole number of servo commands).
    """

    def __init__(self, rig: Rig, motion: MotionGenerator, tcp_pose, servo_hz: float, tick_hz: float,
                 speed_m_s: float = 0.05, rate_rad_s: float = 0.4, gain_1_s: float = 1.5) -> None:
        self.rig, self.motion, self.tcp_pose = rig, motion, tcp_pose
        steps = servo_hz / tick_hz
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise ConfigError(f"path driver: tick rate {tick_hz:g} Hz does not divide the servo rate {servo_hz:g} Hz")
        self.servo_steps = int(round(steps))
        self.servo_dt = 1.0 / servo_hz
        self.tick_dt = 1.0 / tick_hz
        self.speed, self.rate, self.gain = speed_m_s, rate_rad_s, gain_1_s

    def pose(self) -> np.ndarray:
        T = self.tcp_pose(self.rig.joint_state().positions_rad)
        return np.array([T[0, 3], T[1, 3], yaw_of(T)])

    def tick(self, twist: np.ndarray) -> None:
        tick = stream_twist(self.rig, self.motion, twist, self.servo_steps, self.servo_dt, stop_on_fault=True)
        if tick.refused:
            raise RuntimeError("path driver: the rig refused a joint command (joint limit)")
        if tick.faulted:  # the streaming stopped early: never leave a path half-driven without saying so
            raise RuntimeError(f"path driver: the motion generator reported '{tick.status}'")

    def go_to(self, x_m: float, y_m: float, yaw_rad: float, tol_m: float = 1e-3, tol_rad: float = 0.01, timeout_s: float = 60.0) -> bool:
        """Move until within tolerance (True) or the timeout (False)."""
        for _ in range(int(timeout_s / self.tick_dt)):
            p = self.pose()
            err = np.array([x_m - p[0], y_m - p[1], wrap_angle(yaw_rad - p[2])])
            if np.hypot(err[0], err[1]) < tol_m and abs(err[2]) < tol_rad:
                return True
            v = self.gain * err[:2]
            n = np.linalg.norm(v)
            if n > self.speed:
                v *= self.speed / n
            w = float(np.clip(self.gain * err[2], -self.rate, self.rate))
            self.tick(np.array([v[0], v[1], w]))
        return False

    def hold(self, duration_s: float) -> None:
        for _ in range(int(round(duration_s / self.tick_dt))):
            self.tick(np.zeros(3))
