"""Drive the two-arm cell's grippers through 6-DOF waypoints in lockstep (make-task targets, the trials' start jitter).

A saturated pose P-controller at the loop's tick rate: each arm's twist is the gain times its pose error (position and
rotation vector, table frame); both twists are scaled by one common factor so neither exceeds ``speed_m_s`` /
``rate_rad_s`` and the two grippers arrive together on straight lines. The 12-D twist goes through the same dual motion
generator and servo streaming as the loop. Every tick is checked on the arms' kinematics: the grippers not beyond
``stretch_fraction`` of the fiber length apart, no TCP below the table top, the two arms' links (capsules of
``link_radius_m`` around the DH chain) not touching, and no refused command or motion fault — else a one-line
`ConfigError` naming the waypoint.

Named after its cell: it drives two arms holding one fiber together (common speed scaling, gripper-to-gripper
stretch, arm-arm clearance); `coiler.path_driver.PathDriver` drives the planar one (folding the two into one driver is
still to do).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from coiler.core.errors import ConfigError
from coiler.core.geometry import rotation_error
from coiler.core.ur5 import UR5Kinematics
from coiler.path_driver import PathDriver
from coiler.servo import stream_twist

LINK_RADIUS_M = 0.045  # a UR5 link (wrist 75 mm across) with margin, for the arm-arm clearance check


def segment_distance_m(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Shortest distance (m) between the segments p0–p1 and q0–q1 (3D)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a < 1e-12 and e < 1e-12:
        return float(np.linalg.norm(r))
    if a < 1e-12:
        s, t = 0.0, float(np.clip(f / e, 0.0, 1.0))
    else:
        c = float(d1 @ r)
        if e < 1e-12:
            s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
        else:
            b = float(d1 @ d2)
            den = a * e - b * b
            s = float(np.clip((b * f - c * e) / den, 0.0, 1.0)) if den > 1e-12 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                s, t = float(np.clip(-c / a, 0.0, 1.0)), 0.0
            elif t > 1.0:
                s, t = float(np.clip((b - c) / a, 0.0, 1.0)), 1.0
    return float(np.linalg.norm((p0 + s * d1) - (q0 + t * d2)))


def arm_clearance_m(kins: Sequence[UR5Kinematics], qs: Sequence[np.ndarray]) -> float:
    """Smallest distance (m) between the two arms' link axes: the segments joining their DH frame origins and the TCP
    (from the shoulder on; the bases stand far apart)."""
    chains = [np.stack([T[:3, 3] for T in k.frames(q)])[1:] for k, q in zip(kins, qs)]
    return min(segment_distance_m(a0, a1, b0, b1)
               for a0, a1 in zip(chains[0][:-1], chains[0][1:]) for b0, b1 in zip(chains[1][:-1], chains[1][1:]))


class DualPathDriver(PathDriver):
    """Both grippers toward 6-DOF waypoints at ``tick_hz`` through ``motion`` (reset by the caller), checked every tick.

    rig: a `coiler.core.interfaces.Rig`; motion: the dual motion generator (12-D twist → one command per arm); kins: each arm's
    kinematics; fiber_length_m: for the stretch check. Rates, caps and gain as `coiler.path_driver.PathDriver`.
    """

    def __init__(self, rig, motion, kins: Sequence[UR5Kinematics], servo_hz: float, tick_hz: float, fiber_length_m: float,
                 speed_m_s: float = 0.05, rate_rad_s: float = 0.4, gain_1_s: float = 1.5, stretch_fraction: float = 0.97,
                 link_radius_m: float = LINK_RADIUS_M) -> None:
        super().__init__(rig, motion, None, servo_hz, tick_hz, speed_m_s, rate_rad_s, gain_1_s)
        self.kins = list(kins)
        self.max_distance_m = stretch_fraction * fiber_length_m
        self.link_radius_m = link_radius_m

    def poses(self) -> list[np.ndarray]:
        """Both TCP poses (4, 4) from the joint states through the kinematics, arm 0 first."""
        return [k.tcp_pose(js.positions_rad) for k, js in zip(self.kins, self.rig.joint_states())]

    def check(self, where: str) -> None:
        """The arms' state is safe (stretch, table, arm-arm clearance); else a one-line `ConfigError` naming ``where``."""
        qs = [js.positions_rad for js in self.rig.joint_states()]
        T = [k.tcp_pose(q) for k, q in zip(self.kins, qs)]
        dist = float(np.linalg.norm(T[1][:3, 3] - T[0][:3, 3]))
        if dist > self.max_distance_m:
            raise ConfigError(f"{where}: the grippers would be {dist:.3f} m apart, beyond {self.max_distance_m:.3f} m "
                              f"(the fiber would be overstretched)")
        low = min(float(t[2, 3]) for t in T)
        if low < 0.0:
            raise ConfigError(f"{where}: a gripper would go {-low * 1e3:.1f} mm below the table top")
        clearance = arm_clearance_m(self.kins, qs)
        if clearance < 2.0 * self.link_radius_m:
            raise ConfigError(f"{where}: the arms would collide (links {clearance * 1e3:.0f} mm apart, "
                              f"need {2e3 * self.link_radius_m:.0f} mm)")

    def tick(self, u: np.ndarray, where: str = "path") -> None:
        """Stream one tick of the 12-D twist to both arms; a refusal, a motion fault or an unsafe state: `ConfigError`."""
        tick = stream_twist(self.rig, self.motion, u, self.servo_steps, self.servo_dt, stop_on_fault=True,
                            send=self.rig.command_arms)
        if tick.refused:
            raise ConfigError(f"{where}: the arms cannot follow it (a joint command beyond the limits was refused)")
        if tick.faulted:
            raise ConfigError(f"{where}: the arms cannot follow it (the motion generator reported '{tick.status}')")
        self.check(where)

    def go_to(self, targets: Sequence[tuple[np.ndarray, np.ndarray]], where: str, tol_m: float = 1e-3,  # type: ignore[override]
              tol_rad: float = 0.01, timeout_s: float = 60.0, on_tick: Callable[[], None] | None = None) -> None:
        """Move both TCPs to ``targets`` ((position (3,), rotation (3, 3)) per arm); unreached by ``timeout_s``: error."""
        for _ in range(int(timeout_s / self.tick_dt)):
            errs = [(np.asarray(p, float) - T[:3, 3], rotation_error(T[:3, :3], np.asarray(R, float)))
                    for (p, R), T in zip(targets, self.poses())]
            if all(np.linalg.norm(e_p) < tol_m and np.linalg.norm(e_r) < tol_rad for e_p, e_r in errs):
                return
            raw = np.concatenate([np.concatenate([self.gain * e_p, self.gain * e_r]) for e_p, e_r in errs])
            over = max(max(np.linalg.norm(raw[6 * i: 6 * i + 3]) / self.speed, np.linalg.norm(raw[6 * i + 3: 6 * i + 6]) / self.rate)
                       for i in range(len(targets)))
            self.tick(raw / max(1.0, over), where)
            if on_tick is not None:
                on_tick()
        raise ConfigError(f"{where}: not reached within {timeout_s:g} s (out of the arms' reach?)")

    def hold(self, duration_s: float, where: str = "hold") -> None:
        for _ in range(int(round(duration_s / self.tick_dt))):
            self.tick(np.zeros(6 * len(self.kins)), where)
