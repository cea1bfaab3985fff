"""`coiler bench rig`: real-time factor of the simulated rig and its camera's render time, per fiber.

For each fiber the rig is reset (seed 0, default layout) and the gripper is driven around a 5 cm circle at
``--speed`` (ramped up over 0.1 s) by 500 Hz servo setpoints (resolved rate on the TCP Jacobian, tool held
down), for ``--seconds`` of simulated time:

- ``real_time_factor``: simulated seconds per wall second of `command` + `advance` (physics only, no
  rendering); ``real_time_factor_cpu`` the same on this process's CPU time (less sensitive to other jobs on a
  shared machine); ``physics_step_ms`` wall time per physics step.
- ``render_ms_median`` / ``render_ms_p95``: wall time of `capture()` (640×480 RGB + metric depth, arm in view)
  over ``--frames`` frames taken along the same motion; ``render_ms_cpu_median`` its CPU time. For scale: an
  empty 640×480 TinyRenderer frame costs ~10 ms CPU on this machine (measured), which bounds what can be saved.

The measurement is `coiler.bench.rig_measure.measure`, the same for the two-arm cell (`coiler.bench.rig_dual`); the
cells differ in their scripted motion and their own figures.
"""

from __future__ import annotations

import argparse

import numpy as np

from coiler.bench.rig_measure import measure
from coiler.cells import load_cell
from coiler.core.checks import float_range, int_range
from coiler.core.errors import ConfigError
from coiler.core.types import JointCommand


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fibers", nargs="+", default=["fiber_0p6", "fiber_1p0"], help="fiber config names")
    parser.add_argument("--seconds", type=float_range(0.0, 600.0, lo_open=True, unit="s"), default=5.0, help="simulated seconds of motion per fiber, (0, 600]")
    parser.add_argument("--frames", type=int_range(1, 100000), default=40, help="frames rendered per fiber for the render timing (>= 1)")
    parser.add_argument("--speed", type=float_range(0.0, 0.25, lo_open=True, unit="m/s"), default=0.05, help="gripper speed along the circle (m/s), (0, 0.25]")
    parser.add_argument("--cell", choices=("planar", "dual"), default="planar",
                        help="planar: one UR5, fiber clipped on the table (per fiber); dual: two UR5s holding the 0.6 m fiber in the air")


def _servo_command(rig, centre: np.ndarray, radius: float, speed: float, t: float, z0: float, rot0: np.ndarray):
    dt = 1.0 / rig.robot_config.servo_hz
    t_acc = 0.1  # ramp up to speed in 0.1 s (0.5 m/s² at 0.05 m/s)
    arc = 0.5 * speed / t_acc * t * t if t < t_acc else speed * (t - 0.5 * t_acc)
    phase = arc / radius
    target = centre + radius * np.array([np.cos(phase + np.pi), np.sin(phase + np.pi)])
    q = rig.joint_state().positions_rad
    now = rig.arm.tcp_transform(q)
    err_p = np.array([target[0] - now[0, 3], target[1] - now[1, 3], z0 - now[2, 3]])
    r_err = rot0 @ now[:3, :3].T
    err_w = 0.5 * np.array([r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]])
    qd = np.linalg.solve(rig.arm.jacobian(q), np.concatenate([err_p, err_w]) / dt)
    return JointCommand(q + qd * dt, qd)


def _bench_one(fiber: str, seconds: float, frames: int, speed: float) -> dict:
    from sim_rig.rig import SimRig

    with SimRig.from_names(fiber) as rig:
        rig.reset(0)
        t_tool = rig.arm.tcp_transform()
        z0, rot0 = t_tool[2, 3], t_tool[:3, :3].copy()
        radius = 0.05
        centre = t_tool[:2, 3] + np.array([radius, 0.0])  # the circle starts at the gripper
        m = measure(rig, rig.robot_config.servo_hz, lambda t: [_servo_command(rig, centre, radius, speed, t, z0, rot0)], seconds, frames)
    keys = ("real_time_factor", "real_time_factor_cpu", "physics_step_ms", "physics_hz", "segments", "render_ms_median",
            "render_ms_p95", "render_ms_cpu_median", "resolution_px")
    return {**{k: m[k] for k in keys}, "max_joint_gap_mm": round(1e3 * m["extra_after_motion"]["max_joint_gap_m"], 4)}


def _bench_table(args: argparse.Namespace) -> dict:
    return {fiber: _bench_one(fiber, args.seconds, args.frames, args.speed) for fiber in args.fibers}


def _bench_hanging(args: argparse.Namespace) -> dict:
    from coiler.bench.rig_dual import bench_dual

    return bench_dual(args.seconds, args.frames, args.speed)


#: a cell file's ``setup`` -> its bench: the scripted motion and the cell's own figures around `measure`
CELL_BENCHES = {"table_one_arm": _bench_table, "hanging_two_arms": _bench_hanging}


def run(args: argparse.Namespace) -> dict:
    if not (args.seconds > 0 and args.frames >= 1 and args.speed > 0):
        raise ConfigError("bench rig: --seconds and --speed must be > 0, --frames >= 1")
    return CELL_BENCHES[load_cell(getattr(args, "cell", "planar")).setup](args)
