"""`ArmServo`: one kinematic UR5's servo-stream model — command acceptance and the tracked joint trajectory.

The same model as the planar `SimRig` (see its module docstring): a command received at (requested) time t_r with
the arm at q_r moves the joints linearly to q_cmd at t_r + T (T = 1/servo_hz, UR's ``servoj``), then on with q̇_cmd;
after ``command_timeout_s`` without a new command the arm holds. A command is refused (nothing moves) for a wrong
shape, non-finite values, a position outside the joint limits, a velocity above the joint speed limit, or a jump
from the current position larger than the speed limit allows within the timeout. Used by the planar `SimRig` and per
arm by the two-arm cell.
"""

from __future__ import annotations

import numpy as np

from coiler.core.types import JointCommand
from sim_rig.ur5 import UR5


class ArmServo:
    """The servo state of one arm; times are the owning rig's requested clock (s)."""

    def __init__(self, arm: UR5, servo_hz: float, command_timeout_s: float) -> None:
        self.arm = arm
        self.period_s = 1.0 / servo_hz
        self.timeout_s = command_timeout_s
        self.qd_limit = arm.velocity_max_rad_s * (1.0 + 1e-9)
        self.jump_limit = arm.velocity_max_rad_s * command_timeout_s
        self._limit_lists = (arm.lower_rad.tolist(), arm.upper_rad.tolist(), self.qd_limit.tolist(), self.jump_limit.tolist())
        self.reset(arm.joint_positions())

    def reset(self, q_rad: np.ndarray) -> None:
        """Hold at ``q_rad`` (6,), the command clock at 0."""
        self.cmd_q = np.array(q_rad, dtype=float)
        self.cmd_from_q = self.cmd_q.copy()
        self.cmd_qd = np.zeros(6)
        self.cmd_t = 0.0

    def check(self, cmd: JointCommand, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str | None, str]:
        """(q, q̇, the arm's position at t_s, refusal message or None, refusal kind) for ``cmd`` received at ``t_s``;
        changes nothing. Runs at servo rate: the limits are checked in plain floats (NaN fails every comparison)."""
        try:
            q = np.asarray(cmd.positions_rad, dtype=float)
            qd = np.asarray(cmd.velocities_rad_s, dtype=float)
        except (TypeError, ValueError, AttributeError):
            q = qd = np.zeros(0)
        if q.shape != (6,) or qd.shape != (6,):
            return q, qd, None, f"shape {q.shape}/{qd.shape}, expected (6,)/(6,)", "shape"
        now_q, _ = self.target(t_s)
        ok = all(
            lo <= x <= hi and -v <= y <= v and -jl <= x - n <= jl
            for x, y, n, lo, hi, v, jl in zip(q.tolist(), qd.tolist(), now_q.tolist(), *self._limit_lists)
        )
        if ok:
            return q, qd, now_q, None, ""
        reason, kind = self._refusal(q, qd, now_q)
        return q, qd, now_q, reason, kind

    def accept(self, q: np.ndarray, qd: np.ndarray, now_q: np.ndarray, t_s: float) -> None:
        """Make a checked command (q, q̇; ``now_q`` from `check`) the setpoint from ``t_s``."""
        self.cmd_from_q = now_q
        self.cmd_q, self.cmd_qd, self.cmd_t = q.copy(), qd.copy(), t_s

    def _refusal(self, q: np.ndarray, qd: np.ndarray, now_q: np.ndarray) -> tuple[str, str]:
        arm = self.arm
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            return "non-finite value", "nan"
        bad = (q < arm.lower_rad) | (q > arm.upper_rad)
        if bad.any():
            j = int(np.argmax(bad))
            return f"joint {j} position {q[j]:.4f} rad outside [{arm.lower_rad[j]:.4f}, {arm.upper_rad[j]:.4f}]", "position"
        if (np.abs(qd) > self.qd_limit).any():
            j = int(np.argmax(np.abs(qd) / arm.velocity_max_rad_s))
            return f"joint {j} velocity {qd[j]:.4f} rad/s above the limit {arm.velocity_max_rad_s[j]:.4f}", "velocity"
        jump = np.abs(q - now_q)
        j = int(np.argmax(jump / self.jump_limit))
        return f"joint {j} jumps {jump[j]:.4f} rad from the current position (max {self.jump_limit[j]:.4f} rad)", "jump"

    def target(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint position/velocity tracked at ``t_s`` (extrapolated command, hold after the timeout, stop at a limit)."""
        age = t_s - self.cmd_t
        period, timeout = self.period_s, self.timeout_s
        if age < period:
            qd = (self.cmd_q - self.cmd_from_q) / period
            q = self.cmd_from_q + qd * max(age, 0.0)
        elif age <= timeout:
            q, qd = self.cmd_q + self.cmd_qd * (age - period), self.cmd_qd
        else:
            q, qd = self.cmd_q + self.cmd_qd * max(timeout - period, 0.0), np.zeros(6)
        low, high = self.arm.lower_rad, self.arm.upper_rad
        if (q < low).any() or (q > high).any():
            stop = (q < low) | (q > high)
            q = np.clip(q, low, high)
            qd = np.where(stop, 0.0, qd)
        return q, qd

    def holding(self, t_s: float) -> bool:
        """True when the stream has timed out with a non-zero commanded velocity (the arm holds instead)."""
        return t_s - self.cmd_t > self.timeout_s and bool(self.cmd_qd.any())
