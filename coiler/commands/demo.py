"""`coiler demo`: a short, visible run of the simulated rig — the UR5 drags the fiber's free end along a path.

The gripper moves the end along two straight legs (towards the clip, then sideways), each a trapezoidal speed
profile (1 m/s², cruise ``--speed``), as 500 Hz servo setpoints from resolved-rate control (TCP Jacobian, tool
held down). A run folder under ``--out`` (default runs/) gets a few camera frames (PNG), a top-view plot of the
fiber and the gripper path (trajectory.png) and summary.json. Figures: simulated duration, wall time, real-time
factor of the whole run (physics + commands + rendering), max joint gap of the fiber, run folder.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from coiler.core.checks import float_range, int_range, out_dir, seed
from coiler.core.errors import ConfigError
from coiler.core.types import JointCommand


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber config name or YAML path (configs/fibers)")
    parser.add_argument("--seed", type=seed, default=0, help="world seed")
    parser.add_argument("--leg-m", type=float_range(0.0, 0.5, lo_open=True, unit="m"), default=0.12, help="length of each of the two path legs (m)")
    parser.add_argument("--speed", type=float_range(0.0, 0.5, lo_open=True, unit="m/s"), default=0.1, help="cruise speed of the gripper (m/s)")
    parser.add_argument("--frames", type=int_range(0, 10000), default=4, help="camera frames to write (PNG)")
    parser.add_argument("--out", type=out_dir, default="runs", help="folder the run folder is created in")


def _legs(start_xy: np.ndarray, leg_m: float) -> list[np.ndarray]:
    """Two waypoints after the start: towards the clip (origin), then perpendicular (turning left)."""
    towards = -start_xy / max(np.linalg.norm(start_xy), 1e-9)
    a = start_xy + leg_m * towards
    side = np.array([-towards[1], towards[0]])
    return [a, a + leg_m * side]


def _profile(length_m: float, speed: float, accel: float, dt: float) -> np.ndarray:
    """Arc length s(t) sampled at dt of a trapezoidal (or triangular) speed profile from rest to rest."""
    t_acc = speed / accel
    if accel * t_acc * t_acc > length_m:  # triangular
        t_acc = math.sqrt(length_m / accel)
        speed = accel * t_acc
    t_cruise = (length_m - accel * t_acc * t_acc) / speed
    total = 2 * t_acc + t_cruise
    t = np.arange(0.0, total + dt, dt)
    s = np.where(
        t < t_acc, 0.5 * accel * t**2,
        np.where(t < t_acc + t_cruise, 0.5 * accel * t_acc**2 + speed * (t - t_acc),
                 length_m - 0.5 * accel * np.clip(total - t, 0.0, None) ** 2),
    )
    return np.clip(s, 0.0, length_m)


def run(args: argparse.Namespace) -> dict:
    from sim_rig.rig import SimRig

    if not (args.leg_m > 0 and args.speed > 0 and args.frames >= 0):
        raise ConfigError("demo: --leg-m and --speed must be > 0 and --frames >= 0")
    rig = SimRig.from_names(args.fiber)
    try:
        wall0 = time.perf_counter()
        rig.reset(args.seed)
        servo_dt = 1.0 / rig.robot_config.servo_hz
        start = rig.tcp_pose().position_m.copy()
        waypoints = [start[:2]] + _legs(start[:2], args.leg_m)
        path = []  # TCP xy setpoints at servo rate
        for a, b in zip(waypoints[:-1], waypoints[1:]):
            d = b - a
            s = _profile(float(np.linalg.norm(d)), args.speed, 1.0, servo_dt)
            path.extend(a + np.outer(s, d / np.linalg.norm(d)))
        path = np.array(path)
        n = len(path)
        frame_ticks = set(np.linspace(0, n - 1, args.frames).round().astype(int).tolist()) if args.frames else set()
        run_dir = args.out / f"{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S')}_demo_{rig.fiber_config.name}_s{args.seed}"
        i = 1
        while run_dir.exists():
            run_dir = args.out / f"{run_dir.name}_{i}"
            i += 1
        run_dir.mkdir(parents=True)
        t_tool = rig.arm.tcp_transform()
        z0, rot0 = t_tool[2, 3], t_tool[:3, :3]
        snapshots, gaps, frames_written, refused = [], [], [], 0
        render_s = 0.0
        for k in range(n):
            q = rig.joint_state().positions_rad
            now = rig.arm.tcp_transform(q)
            nxt = path[min(k + 1, n - 1)]
            # resolved rate with position feedback: reach the next setpoint in one servo period, tool held down
            err_p = np.array([nxt[0] - now[0, 3], nxt[1] - now[1, 3], z0 - now[2, 3]])
            r_err = rot0 @ now[:3, :3].T
            err_w = 0.5 * np.array([r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0], r_err[1, 0] - r_err[0, 1]])
            qd = np.linalg.solve(rig.arm.jacobian(q), np.concatenate([err_p, err_w]) / servo_dt)
            if not rig.command(JointCommand(q + qd * servo_dt, qd)):
                refused += 1
            rig.advance(servo_dt)
            if k % int(round(0.1 / servo_dt)) == 0 or k == n - 1:  # 10 Hz record
                truth = rig.truth()
                snapshots.append((truth.time_s, truth.keypoints_m[:, :2].copy(), truth.gripper.position_m[:2].copy()))
                gaps.append(truth.extra["max_joint_gap_m"])
            if k in frame_ticks:
                r0 = time.perf_counter()
                frame = rig.capture()
                render_s += time.perf_counter() - r0
                name = run_dir / f"frame_{len(frames_written):02d}_t{frame.timestamp_s:05.2f}s.png"
                import imageio.v2 as imageio

                imageio.imwrite(name, frame.rgb)
                frames_written.append(name.name)
        wall = time.perf_counter() - wall0
        sim_s = rig.time_s()
        _plot(run_dir / "trajectory.png", snapshots, path, rig.fiber_config.name)
        result = {
            "fiber": rig.fiber_config.name,
            "seed": args.seed,
            "duration_s": round(sim_s, 3),
            "wall_s": round(wall, 3),
            "real_time_factor": round(sim_s / wall, 2),
            "render_ms_mean": round(1e3 * render_s / max(len(frames_written), 1), 2),
            "max_joint_gap_mm": round(1e3 * float(np.max(gaps)), 4),
            "end_tracking_error_mm": round(1e3 * float(np.linalg.norm(snapshots[-1][1][-1] - snapshots[-1][2])), 3),
            "refused_commands": refused,
            "frames": frames_written,
            "run_dir": str(run_dir),
        }
        (run_dir / "summary.json").write_text(json.dumps(result, indent=2))
        print(f"coiler demo: wrote {len(frames_written)} frames and trajectory.png to {run_dir}", file=sys.stderr)
        return result
    finally:
        rig.close()


def _plot(path: Path, snapshots, gripper_path: np.ndarray, fiber_name: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    cmap = plt.get_cmap("viridis")
    picks = np.linspace(0, len(snapshots) - 1, min(6, len(snapshots))).round().astype(int)
    for j, i in enumerate(picks):
        t, kp, _ = snapshots[i]
        ax.plot(kp[:, 0] * 100, kp[:, 1] * 100, "o-", ms=3, color=cmap(j / max(len(picks) - 1, 1)), label=f"t = {t:.1f} s")
    ax.plot(gripper_path[:, 0] * 100, gripper_path[:, 1] * 100, "k--", lw=1, label="gripper path")
    ax.plot([0], [0], "ks", label="clip")
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm, table frame)")
    ax.set_ylabel("y (cm)")
    ax.set_title(f"coiler demo: {fiber_name}, 13 markers (truth)")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
