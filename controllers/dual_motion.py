"""Two arms' 6-DOF TCP twists → jerk-limited UR5 joint commands, both streamed in lockstep.

One `controllers.motion.TwistMotion` per arm (Cartesian Ruckig twist shaping → damped least squares → joint-space
Ruckig limit filter; see its docstring), each with its arm's `RobotConfig`, whose base mount places the arm's DH frame
0 in the table frame: both twists are given in the table frame. Every servo cycle `step(u)` splits the 12-D control
u = [arm 0 twist, arm 1 twist] (`coiler.core.types.DUAL_TWIST`) and steps both generators once.

Each arm's generator holds the table-top hard limit on its own commands (``tcp_limit_m``: no servo command puts that
arm's TCP below it; see `controllers.motion`). The fiber is held by both tools, so the arms act together on faults: a malformed control (wrong length, NaN) makes
both decelerate (each a joint-space stop, status ERROR); an internal error of one arm's generator on a valid twist
latches a protective stop of both (one arm braking while the other goes on would pull the fiber), as does `stop()`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from coiler.core.errors import CoilerError
from coiler.core.geometry import matrix_quat
from coiler.core.schemas import RobotConfig
from coiler.core.types import DUAL_N_U, JointCommand, JointState, MotionStatus, Pose
from coiler.core.ur5 import UR5Kinematics
from controllers.config import MotionConfig
from controllers.motion import TwistMotion

_SEVERITY = {MotionStatus.OK: 0, MotionStatus.SINGULAR: 1, MotionStatus.LIMITED: 2, MotionStatus.FLOOR: 3, MotionStatus.STOPPED: 4,
             MotionStatus.ERROR: 5}
_BAD = (math.nan,) * 6  # a twist each TwistMotion rejects: its decelerating (joint-space stop) command


def worst_status(statuses: Sequence[MotionStatus]) -> MotionStatus:
    """The most severe of the arms' statuses (OK < SINGULAR < LIMITED < FLOOR < STOPPED < ERROR)."""
    return max(statuses, key=_SEVERITY.__getitem__)


def tcp_pose(kinematics: UR5Kinematics, q) -> Pose:
    """The TCP `Pose` (table frame) of an arm at joint angles q (6,) rad."""
    T = kinematics.tcp_pose(q)
    return Pose(position_m=T[:3, 3].copy(), quaternion_xyzw=matrix_quat(T[:3, :3]))


class DualTwistMotion:
    """Both arms' `TwistMotion`s in lockstep: `step(u (12,))` → one `JointCommand` per arm (arm 0 first).

    All arms must share the servo rate. `status` is the worst of the arms' statuses (`statuses` per arm).
    """

    def __init__(self, arms: Sequence[RobotConfig], config: MotionConfig | None = None) -> None:
        if len(arms) != 2:
            raise CoilerError(f"dual motion: expected 2 arms, got {len(arms)}")
        rates = {float(a.servo_hz) for a in arms}
        if len(rates) != 1:
            raise CoilerError(f"dual motion: the arms' servo_hz differ ({sorted(rates)}); lockstep needs one rate")
        self.arms = tuple(TwistMotion(a, config) for a in arms)
        self.kinematics = tuple(m.kinematics for m in self.arms)
        self.dt_s = self.arms[0].dt_s
        self.statuses = tuple(m.status for m in self.arms)
        self.status = MotionStatus.ERROR

    def reset(self, states: Sequence[JointState]) -> None:
        """Start both arms from their measured joint states (arm 0 first); clears a protective stop.

        Raises `CoilerError` for a wrong number of states or a state `TwistMotion.reset` rejects (naming the arm).
        """
        if len(states) != len(self.arms):
            raise CoilerError(f"dual motion reset: expected {len(self.arms)} joint states, got {len(states)}")
        for i, (motion, state) in enumerate(zip(self.arms, states)):
            try:
                motion.reset(state)
            except CoilerError as err:
                raise CoilerError(f"arm {i}: {err}") from None
        self._update_status()

    def stop(self) -> None:
        """Protective stop of both arms (jerk-limited braking on their paths) until `resume()` or `reset()`."""
        for m in self.arms:
            m.stop()

    def resume(self) -> None:
        """Release a protective stop of both arms."""
        for m in self.arms:
            m.resume()

    @property
    def stopped(self) -> bool:
        """True while a protective stop is latched (on either arm)."""
        return any(m.stopped for m in self.arms)

    @property
    def floor_overrides(self) -> int:
        """Servo commands (both arms, since `reset`) the table-top hard limit changed (`TwistMotion._emit`)."""
        return sum(m.floor_overrides for m in self.arms)

    def tcp_poses(self, states: Sequence[JointState]) -> tuple[Pose, ...]:
        """Both TCP poses (table frame) from measured joint states, by each arm's kinematics (no simulator)."""
        return tuple(tcp_pose(k, s.positions_rad) for k, s in zip(self.kinematics, states))

    def commanded_positions(self) -> np.ndarray:
        """(2, 6) the arms' current commanded joint positions (rad)."""
        return np.stack([m.commanded_positions() for m in self.arms])

    def commanded_velocities(self) -> np.ndarray:
        """(2, 6) the arms' current commanded joint velocities (rad/s)."""
        return np.stack([m.commanded_velocities() for m in self.arms])

    def step(self, u: np.ndarray) -> tuple[JointCommand, ...]:
        """One servo cycle of both arms towards u = [arm 0 twist, arm 1 twist] (12,). Never raises after `reset`."""
        try:
            uv = np.asarray(u, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            uv = None
        valid = uv is not None and uv.shape == (DUAL_N_U,) and bool(np.all(np.isfinite(uv)))
        twists = (uv[:6], uv[6:]) if valid else (_BAD,) * len(self.arms)  # invalid: both decelerate, status ERROR
        cmds = tuple(m.step(t) for m, t in zip(self.arms, twists))
        if valid and any(m.status is MotionStatus.ERROR for m in self.arms):
            self.stop()  # one arm's generator failed on a valid twist: both brake from the next cycle on
        self._update_status()
        return cmds

    def snapshot(self) -> tuple:
        """Both arms' generator states (`TwistMotion.snapshot`), for `restore`."""
        return tuple(m.snapshot() for m in self.arms), self.statuses, self.status

    def restore(self, snap: tuple) -> None:
        """Go back to a `snapshot`."""
        arms, self.statuses, self.status = snap
        for m, s in zip(self.arms, arms):
            m.restore(s)

    def _update_status(self) -> None:
        self.statuses = tuple(m.status for m in self.arms)
        self.status = worst_status(self.statuses)
