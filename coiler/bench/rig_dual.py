"""`coiler bench rig --cell dual`: real-time factor and render time of the two-arm cell (0.6 m fiber, self-contact on).

The cell is reset (seed 0) and both grippers are driven in 6 DOF for ``seconds`` of simulated time by 500 Hz servo
setpoints (resolved rate on each arm's TCP Jacobian): each TCP runs around a 5 cm circle in its vertical plane across
the span at ``speed`` (ramped up over 0.1 s; arm 1 a quarter turn ahead, so the span varies between 0.38 and 0.52 m of the
0.6 m fiber), while its tool rolls ±0.2 rad about the span axis and yaws ±0.2 rad (period 2 s). Figures as for the
planar bench (`coiler.bench.rig`): ``real_time_factor`` (simulated s per wall s of `command_arms` + `advance`, no
rendering), its CPU-time form, ``physics_step_ms``, and ``render_ms_median`` / ``_p95`` of `capture()` (the overhead
camera, 640×480 RGB + depth, both arms drawn) and ``render_views_ms_median`` of `capture_views()` (every camera of
configs/cameras_dual.yaml, what the 3D sensor reads each tick) over ``frames`` frames at 10 Hz along the motion; plus the worst
self-clearance and clamp error seen at the frames (a check that the motion held the fiber).

Named after its cell: its motion (both TCPs circling across the span with rolling tools) is the two-arm cell's; the
measurement is the one of every cell (`coiler.bench.rig_measure.measure`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from coiler.bench.rig_measure import measure
from coiler.dual_rig_motion import arm_servo_command


def _targets(starts, rots, radius: float, speed: float, t: float):
    """Both TCP targets (position, rotation) at time t."""
    t_acc = 0.1
    arc = 0.5 * speed / t_acc * t * t if t < t_acc else speed * (t - 0.5 * t_acc)
    out = []
    for i, (p0, r0) in enumerate(zip(starts, rots)):
        d = 0.5 * math.pi * i  # arm 1 a quarter turn ahead: the span varies within [0.38, 0.52] m
        phase = arc / radius + d
        # a circle in the x-z plane through the start point (x along the span)
        offset = radius * np.array([math.cos(phase) - math.cos(d), 0.0, math.sin(phase) - math.sin(d)])
        wobble = 0.2 * math.sin(math.pi * t) * min(1.0, t / 0.5)
        rot = Rotation.from_rotvec([wobble, 0.0, 0.0]).as_matrix() @ Rotation.from_rotvec([0.0, 0.0, 0.5 * wobble]).as_matrix() @ r0
        out.append((p0 + offset, rot))
    return out


def bench_dual(seconds: float, frames: int, speed: float, fiber: str = "fiber_0p6") -> dict:
    from sim_rig.dual import DualArmRig

    with DualArmRig.from_names(fiber) as rig:
        rig.reset(0)
        servo_hz = rig.robots.arms[0].servo_hz
        tcp = [arm.tcp_transform() for arm in rig.arms]
        starts = [t[:3, 3].copy() for t in tcp]
        rots = [t[:3, :3].copy() for t in tcp]

        def commands_at(t: float) -> list:
            states = rig.joint_states()
            return [arm_servo_command(arm, s.positions_rad, tp, tr, 1.0 / servo_hz)
                    for arm, s, (tp, tr) in zip(rig.arms, states, _targets(starts, rots, 0.05, speed, t))]

        m = measure(rig, servo_hz, commands_at, seconds, frames)
        at = m.pop("extra_at_frames")
        m.pop("extra_after_motion")
        return {"cell": "dual", "fiber": fiber, **m, "solver_iterations": rig.config.solver_iterations,
                "views": list(rig.camera_names),
                "min_self_clearance_mm": round(1e3 * min(e["self_clearance_m"] for e in at), 3),
                "max_clamp_error_mm": round(1e3 * max(max(e["clamp_errors_m"]) for e in at), 4)}
