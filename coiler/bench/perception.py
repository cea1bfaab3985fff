"""`coiler bench perception`: keypoint accuracy, identity and speed of `MarkerSensor` on the simulated rig.

Procedure (seeded, deterministic apart from the timings): reset the rig, calibrate the camera from the board
images as `coiler calibrate` does (or load ``--calibration``), then for ``--frames`` 10 Hz ticks: capture a frame,
time `MarkerSensor.step`, compare with the rig's ground truth, and drive the gripper through seeded random
waypoints over the fiber's half-plane (`_WaypointTwist`) with `controllers.motion.TwistMotion` at servo rate —
the arm sweeps over the fiber, hides markers and drags the fiber's end across its own body.

Figures (errors in the table plane, xy, mm):
- ``median_error_mm`` / ``p95_error_mm``: over every marker of every frame that is not ``lost`` (seen and filled in);
  ``seen_*`` and ``filled_*`` split them.
- ``ordering_errors``: (frame, marker) pairs, marker seen, whose estimate is nearer another marker's truth than its own
  and more than a bead radius from its own (an identity swap or a spurious blob taken as a marker; two beads lying on
  top of each other at a crossing are not told apart by nearness and are not counted).
- ``occluded_frames``: frames with at least one hidden marker (confidence 0); ``degraded_frames`` / ``lost_frames``:
  frames with that status (degraded also counts partly hidden beads).
- ``max_marker_height_mm``: the highest true marker above the table (a 2D task assumes the fiber stays on it).
- ``ms_per_frame_median`` / ``ms_per_frame_p95``: wall time of `step` (detection + tracking) per frame; the
  ``cpu_ms_*`` twins are the thread's CPU time, which other load on the machine does not inflate.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from coiler.core.checks import float_range, in_file, int_range, seed
from coiler.core.errors import ConfigError
from coiler.core.types import SensorStatus
from coiler.core.ur5 import UR5Kinematics
from coiler.rig_calibration import calibrate_rig, pose_error
from coiler.servo import stream_twist
from controllers.motion import TwistMotion
from perception.calibration import load_calibration
from perception.config import load_perception_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber config name or YAML path (default fiber_0p6)")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the rig reset and the arm motion (default 0)")
    parser.add_argument("--frames", type=int_range(1, 100000), default=300, help="number of 10 Hz frames (default 300, at least 1)")
    parser.add_argument("--speed", type=float_range(0.0, 0.25, lo_open=True, unit="m/s"), default=0.06, help="max gripper speed of the random motion (m/s, default 0.06)")
    parser.add_argument("--segment-s", type=float_range(0.0, 600.0, lo_open=True, unit="s"), default=4.0, help="at most this long toward each random waypoint (s, default 4)")
    parser.add_argument("--calibration", type=in_file, default=None, help="calibration file to use (default: calibrate from board images first)")
    parser.add_argument("--perception", default=None, help="perception config YAML (default configs/perception.yaml)")
    parser.add_argument(
        "--layout", choices=("arc", "straight"), default="arc",
        help="initial fiber layout: the rig's arc (configs/rig.yaml, as the tasks start; default) or straight along +x",
    )
    parser.add_argument("--no-gripper-hint", action="store_true", help="do not give the sensor the gripper position from kinematics")
    parser.add_argument(
        "--cell", choices=("planar", "dual"), default="planar",
        help="planar: the one-arm rig and its camera (default); dual: the two-camera 3D sensor on the two-arm cell "
        "(coiler/bench/perception_dual.py)",
    )
    parser.add_argument("--cameras", type=in_file, default=None, help="--cell dual: camera set YAML (default configs/cameras_dual.yaml)")
    parser.add_argument("--seeds", type=int_range(1, 1000), default=1,
                        help="--cell dual: run this many seeds (seed, seed + 1, ...), --frames each, figures pooled (default 1)")
    parser.add_argument("--scene", choices=("rig", "synthetic"), default="rig",
                        help="--cell dual: rig = the DualArmRig's physics and truth (default); synthetic = beads on a known curve "
                        "(coiler/dual_scene.py)")


class _WaypointTwist:
    """Seeded planar twist (vx, vy, ωz) that drives the gripper through random waypoints over the fiber's half-plane.

    Waypoints alternate between a random point of the half-plane y ≥ 0 (bearing 0–150° from the clip) and a point
    beyond the fiber's middle marker as seen from the gripper, all kept at 35–85 % of the fiber length from the
    clip (the fiber is never pulled taut): the gripper and wrist pass over the fiber's body, hiding markers, and the
    fiber's end is dragged across its own body (swap-provoking). Speed ≤ speed_m_s, first-order smoothing per tick.
    """

    def __init__(self, rng: np.random.Generator, speed_m_s: float, segment_s: float, clip_xy_m: np.ndarray, length_m: float) -> None:
        self.rng, self.speed, self.segment_s = rng, speed_m_s, segment_s
        self.clip, self.length = clip_xy_m, length_m
        self.waypoint = None
        self.count = 0
        self.wz = 0.0
        self.current = np.zeros(3)
        self.next_change_s = 0.0

    def _new_waypoint(self, tcp_xy_m: np.ndarray, truth_xy_m: np.ndarray) -> None:
        self.count += 1
        if self.count % 2 == 0:
            # cross the fiber: to the far side of its middle marker as seen from the gripper (the bench may read the
            # truth to script the motion; the sensor never sees it) — the gripper passes over the fiber's body
            mid = truth_xy_m[len(truth_xy_m) // 2]
            wp = mid + 0.6 * (mid - tcp_xy_m)
        else:
            r = self.length * self.rng.uniform(0.35, 0.85)
            b = math.radians(self.rng.uniform(0.0, 150.0))
            wp = self.clip + r * np.array([math.cos(b), math.sin(b)])
        d = wp - self.clip  # keep it 35–85 % of the length from the clip, y ≥ −0.04 m (the tasks' gripper box)
        r = float(np.clip(np.linalg.norm(d), 0.35 * self.length, 0.85 * self.length))
        wp = self.clip + r * d / max(np.linalg.norm(d), 1e-9)
        wp[1] = max(wp[1], self.clip[1] - 0.04)
        self.waypoint = wp
        self.wz = self.rng.uniform(-0.3, 0.3)

    def __call__(self, t_s: float, tcp_xy_m: np.ndarray, truth_xy_m: np.ndarray) -> np.ndarray:
        if self.waypoint is None or t_s >= self.next_change_s or np.linalg.norm(self.waypoint - tcp_xy_m) < 0.01:
            self._new_waypoint(tcp_xy_m, truth_xy_m)
            self.next_change_s = t_s + self.segment_s
        v = 1.0 * (self.waypoint - tcp_xy_m)
        n = np.linalg.norm(v)
        if n > self.speed:
            v *= self.speed / n
        goal = np.array([v[0], v[1], self.wz])
        self.current += 0.3 * (goal - self.current)
        return self.current.copy()


def _percentile(values: list[float] | np.ndarray, q: float) -> float:
    a = np.asarray(values, dtype=float)
    return float(np.percentile(a, q)) if a.size else float("nan")


def run(args: argparse.Namespace) -> dict:
    if getattr(args, "cell", "planar") == "dual":
        from coiler.bench.perception_dual import run_dual

        return run_dual(args)
    from perception.sensor import MarkerSensor
    from sim_rig.rig import SimRig

    if args.frames < 1:
        raise ConfigError(f"--frames: expected an integer >= 1, got {args.frames}")
    if not (0.0 < args.speed <= 0.25):
        raise ConfigError(f"--speed: expected a gripper speed in (0, 0.25] m/s, got {args.speed}")
    cfg = load_perception_config(args.perception)
    given = load_calibration(args.calibration) if args.calibration else None  # a bad file fails before any work
    rig = SimRig.from_names(args.fiber)
    try:
        layout = np.array([[0.0, 0.0], [rig.fiber_config.length_m, 0.0]]) if args.layout == "straight" else None
        rig.reset(args.seed, layout_m=layout)
        calib_figures = {}
        if given is not None:
            calib = given
        else:
            calib, _ = calibrate_rig(rig, cfg)
            centre_mm, angle_deg = pose_error(calib, rig.camera_config)
            calib_figures = {"calibration_centre_error_mm": round(centre_mm, 3), "calibration_rotation_error_deg": round(angle_deg, 4)}
        fiber = rig.fiber_config
        clip_xy = np.asarray(rig.config.clip_position_m, dtype=float)
        tracking = cfg.tracking.model_copy(update={"n_markers": fiber.n_markers})
        sensor = MarkerSensor(
            cfg.model_copy(update={"tracking": tracking}), calib, fiber.length_m / (fiber.n_markers - 1), clip_xy,
            clip_heading_rad=rig.config.clip_yaw_rad,
        )
        kinematics = UR5Kinematics(rig.robot_config)
        motion = TwistMotion(rig.robot_config)
        motion.reset(rig.joint_state())
        servo_dt = 1.0 / rig.robot_config.servo_hz
        servo_per_tick = int(round(0.1 / servo_dt))
        home = rig.tcp_pose().position_m[:2].copy()
        twist_of = _WaypointTwist(np.random.default_rng(args.seed), args.speed, args.segment_s, clip_xy, fiber.length_m)

        all_err, seen_err, filled_err, step_ms, cpu_ms = [], [], [], [], []
        ordering_errors = occluded = lost = degraded = refused = 0
        max_height_m = 0.0
        hidden_counts = np.zeros(fiber.n_markers, dtype=int)
        for k in range(args.frames):
            frame = rig.capture()
            # the gripper holds the fiber's end: its TCP from joint state + forward kinematics, as the loop has it
            hint = None if args.no_gripper_hint else kinematics.tcp_pose(rig.joint_state().positions_rad)[None, :3, 3]
            t0, c0 = time.perf_counter(), time.thread_time()
            kp = sensor.step((frame,), hint)
            step_ms.append((time.perf_counter() - t0) * 1e3)
            cpu_ms.append((time.thread_time() - c0) * 1e3)
            truth3 = rig.truth().keypoints_m
            truth = truth3[:, :2]
            max_height_m = max(max_height_m, float(truth3[:, 2].max()))
            if kp.status == SensorStatus.LOST:
                lost += 1
            else:
                degraded += int(kp.status == SensorStatus.DEGRADED)
                err = np.linalg.norm(kp.positions_m[:, :2] - truth, axis=1) * 1e3
                seen = kp.confidence > 0
                all_err.extend(err.tolist())
                seen_err.extend(err[seen].tolist())
                filled_err.extend(err[~seen].tolist())
                hidden_counts += ~seen
                if not seen.all():
                    occluded += 1
                dist = np.linalg.norm(kp.positions_m[seen, None, :2] - truth[None, :, :], axis=2)
                wrong = np.argmin(dist, axis=1) != np.nonzero(seen)[0]
                # beads closer than a bead radius (a crossing) are not told apart by nearness: not an error
                ordering_errors += int(np.sum(wrong & (err[seen] > 0.5e3 * fiber.marker_diameter_m)))
            twist = twist_of(rig.time_s(), rig.tcp_pose().position_m[:2], truth)
            refused += stream_twist(rig, motion, twist, servo_per_tick, servo_dt).refused
            if (k + 1) % 50 == 0:
                print(f"bench perception: {k + 1}/{args.frames} frames", file=sys.stderr)
        gripper_travel_m = float(np.linalg.norm(rig.tcp_pose().position_m[:2] - home))
    finally:
        rig.close()
    return {
        "fiber": fiber.name,
        "seed": args.seed,
        "layout": args.layout,
        "gripper_hint": not args.no_gripper_hint,
        "frames": args.frames,
        "median_error_mm": round(_percentile(all_err, 50), 3),
        "p95_error_mm": round(_percentile(all_err, 95), 3),
        "seen_median_error_mm": round(_percentile(seen_err, 50), 3),
        "seen_p95_error_mm": round(_percentile(seen_err, 95), 3),
        "filled_median_error_mm": round(_percentile(filled_err, 50), 3),
        "filled_p95_error_mm": round(_percentile(filled_err, 95), 3),
        "ordering_errors": ordering_errors,
        "occluded_frames": occluded,
        "degraded_frames": degraded,
        "lost_frames": lost,
        "hidden_marker_frames": hidden_counts.tolist(),
        "ms_per_frame_median": round(_percentile(step_ms, 50), 3),
        "ms_per_frame_p95": round(_percentile(step_ms, 95), 3),
        "cpu_ms_per_frame_median": round(_percentile(cpu_ms, 50), 3),
        "cpu_ms_per_frame_p95": round(_percentile(cpu_ms, 95), 3),
        "refused_commands": refused,
        "max_marker_height_mm": round(max_height_m * 1e3, 1),
        "final_gripper_offset_m": round(gripper_travel_m, 4),
        **calib_figures,
    }
