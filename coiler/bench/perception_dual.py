"""`coiler bench perception --cell dual`: 3D keypoint accuracy, identity and speed of `MultiViewMarkerSensor`.

Two scenes (``"scene"`` in the output):

- ``rig`` (default, `run_rig`): the `DualArmRig` — its physics, its rendered views (`capture_views`) and its truth.
  The sensor is `coiler.dual_perception.make_dual_sensor` (every camera calibrated in the rig, cached); both arms
  follow seeded smooth 6-DOF motions of their TCPs (`RigMotion`: in and out of the fiber's plane, up and down, the
  tools rolled about the span — twisting the fiber — and tilted), ``--seeds`` seeds of ``--frames`` 10 Hz frames each.
  Extra figures for the diagnosis: per-marker errors and per-view seen fractions, the largest gripper distance (of
  the fiber length) and clamp error, how far the markers left the vertical plane through the grippers
  (``max_out_of_plane_mm``) and the tools turned from their start (``max_tool_rotation_deg``), refused commands.
- ``synthetic`` (`run_synthetic`): `coiler.dual_scene.DualScene`, the fiber's beads on a known 3D curve of the
  fiber's length between two gripper TCPs, rendered by the cell's two cameras (configs/cameras_dual.yaml) with
  TinyRenderer. Procedure (seeded; deterministic apart from the timings): calibrate both cameras from the ChArUco
  board images as `coiler calibrate` does, then for ``--frames`` 10 Hz ticks move the grippers toward seeded random waypoints (≤ ``--speed``), vary the
hanging arc's sideways bend and an out-of-plane coil turn, swing each arm's elbow between "up" (over the fiber in the
overhead view) and "toward the oblique camera" (in front of the fiber in that view), render both views, time
`MultiViewMarkerSensor.step` on them and compare with the curve's markers.

Figures (3D errors, mm): ``median_error_mm`` / ``p95_error_mm`` over every marker of every frame that is not
``lost`` (the two end markers, often hidden in their grippers, are placed at the grippers' TCPs, where they are:
``interior_*`` leaves them out); ``two_view_*``, ``one_view_*``, ``filled_*`` split the markers by how many
views saw them. ``ordering_errors``: (frame, marker) pairs, marker seen, nearer another marker's truth than its own and
more than a bead radius from its own. ``ms_per_frame_*``: wall time of one `step` (both views: detection,
assignment, triangulation, fill-in); ``cpu_ms_*``: the thread's CPU time (not inflated by other load);
``render_ms_median``: rendering both views (not part of the sensor).

Named after its cell: it scores the two-view 3D sensor (triangulation, two views' visibility); its synthetic and
rig runs are still written beside the planar bench's (folding them into one per cell is still to do).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from coiler.core.config import load_named
from coiler.core.errors import UsageError
from coiler.core.geometry import rotation_angle_deg
from coiler.core.schemas import FiberConfig
from coiler.core.types import SensorStatus
from coiler.dual_perception import gripper_positions_m, make_dual_sensor
from coiler.dual_rig_motion import RigMotion, arm_servo_command
from coiler.rig_calibration import pose_error
from perception.calibration import estimate_camera
from perception.camera_model import CameraPose, Intrinsics
from perception.multiview_config import load_multiview_config


def _percentile(values, q: float, digits: int = 3) -> float | None:
    """The q-th percentile rounded, or None (JSON null) when there are no values (e.g. no marker was filled in)."""
    a = np.asarray(values, dtype=float)
    return round(float(np.percentile(a, q)), digits) if a.size else None


def _add_errors(errs: dict[str, list], err_mm: np.ndarray, views: np.ndarray) -> None:
    """Append one frame's per-marker errors (mm) to the groups: all, interior (ends excluded), seen in two views, in
    one view, and interior markers filled in (seen in none)."""
    errs["all"].extend(err_mm.tolist())
    errs["interior"].extend(err_mm[1:-1].tolist())
    errs["two"].extend(err_mm[views >= 2].tolist())
    errs["one"].extend(err_mm[views == 1].tolist())
    errs["filled"].extend(err_mm[1:-1][views[1:-1] == 0].tolist())


def _error_figures(errs: dict[str, list]) -> dict:
    """Median and p95 (mm) of every error group of `_add_errors`."""
    out = {"median_error_mm": _percentile(errs["all"], 50, 3), "p95_error_mm": _percentile(errs["all"], 95, 3)}
    for key, name in (("interior", "interior"), ("two", "two_view"), ("one", "one_view"), ("filled", "filled")):
        out[f"{name}_median_error_mm"] = _percentile(errs[key], 50, 3)
        out[f"{name}_p95_error_mm"] = _percentile(errs[key], 95, 3)
    return out


def _timing_figures(step_ms: list, cpu_ms: list, render_ms: list) -> dict:
    """The sensor's wall and CPU time per tick (all views) and the render time, ms."""
    return {
        "ms_per_frame_median": _percentile(step_ms, 50, 3),
        "ms_per_frame_p95": _percentile(step_ms, 95, 3),
        "cpu_ms_per_frame_median": _percentile(cpu_ms, 50, 3),
        "cpu_ms_per_frame_p95": _percentile(cpu_ms, 95, 3),
        "render_ms_median": _percentile(render_ms, 50, 2),
    }


class _SceneMotion:
    """Seeded motion of the synthetic cell: gripper waypoints, arc bend, coil turn, elbow swing (all smooth)."""

    HOME = np.array([[-0.21, 0.30, 0.35], [0.21, 0.30, 0.35]])
    BOX = np.array([0.08, 0.12, 0.08])  # waypoints within home ± this (m)

    def __init__(self, rng: np.random.Generator, speed_m_s: float, length_m: float) -> None:
        self.rng, self.speed, self.length = rng, speed_m_s, length_m
        self.grippers = self.HOME.copy()
        self.waypoints = self.HOME.copy()
        self.periods = rng.uniform(6.0, 16.0, size=7)
        self.phases = rng.uniform(0.0, 2 * np.pi, size=7)

    def _wave(self, i: int, t: float) -> float:
        return math.sin(2 * math.pi * t / self.periods[i] + self.phases[i])

    def step(self, t_s: float, dt_s: float) -> tuple[np.ndarray, dict, np.ndarray]:
        for i in range(2):
            if np.linalg.norm(self.waypoints[i] - self.grippers[i]) < 0.01:
                self.waypoints[i] = self.HOME[i] + self.rng.uniform(-1.0, 1.0, 3) * self.BOX
            d = self.waypoints[i] - self.grippers[i]
            n = np.linalg.norm(d)
            self.grippers[i] = self.grippers[i] + d * min(1.0, self.speed * dt_s / max(n, 1e-9))
        # keep the grippers 0.55–0.8 L apart: the fiber hangs, never taut
        chord = self.grippers[1] - self.grippers[0]
        dist = float(np.linalg.norm(chord))
        target = float(np.clip(dist, 0.55 * self.length, 0.8 * self.length))
        if target != dist:
            mid, e = 0.5 * (self.grippers[0] + self.grippers[1]), chord / dist
            self.grippers = np.array([mid - 0.5 * target * e, mid + 0.5 * target * e])
        shape = {
            "lateral_m": 0.10 * self._wave(0, t_s),
            "loop_radius_m": max(0.0, 0.06 * self._wave(1, t_s)),
            "loop_tilt_rad": 1.2 * self._wave(2, t_s),
        }
        hints = []
        for i in range(2):
            a = 0.8 + 0.7 * self._wave(3 + i, t_s)  # 0.1 rad: toward the oblique camera; 1.5 rad: straight up
            inward = (1.0 if i == 0 else -1.0) * 2.0 * max(0.0, self._wave(5 + i, t_s))  # leaning over the fiber
            hints.append([inward, -math.cos(a), math.sin(a)])
        return self.grippers.copy(), shape, np.asarray(hints)


def run_synthetic(args: argparse.Namespace) -> dict:
    """The multi-view sensor on the synthetic scene (see the module docstring)."""
    from coiler.dual_scene import DualScene, fiber_markers
    from perception.multiview import MultiViewMarkerSensor
    from sim_rig.camera import load_camera_set

    if args.calibration:
        raise UsageError("--calibration: not used with --cell dual (both cameras are calibrated from the board images)")
    if args.no_gripper_hint:
        raise UsageError("--no-gripper-hint: not supported with --cell dual (the grippers' TCPs order the markers)")
    if getattr(args, "seeds", 1) != 1:
        raise UsageError("--seeds: only with --scene rig (the synthetic scene runs one seed, --seed)")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    cams = load_camera_set(getattr(args, "cameras", None))
    cfg = load_multiview_config(args.perception)
    cfg = cfg.model_copy(update={"tracking": cfg.tracking.model_copy(update={"n_markers": fiber.n_markers})})
    scene = DualScene(cams.cameras, fiber.n_markers, bead_diameter_m=fiber.marker_diameter_m)
    try:
        calibs, calib_figures = [], {}
        for (name, cam), images in zip(cams.cameras.items(), scene.board_images(cfg.calibration)):
            res = estimate_camera(images, Intrinsics.from_camera_config(cam), cfg.calibration)
            truth = CameraPose.from_look_at(cam.position_m, cam.look_at_m, cam.up)
            calib_figures[f"calibration_{name}_centre_error_mm"] = round(float(np.linalg.norm(res.pose.centre_m - truth.centre_m)) * 1e3, 3)
            calib_figures[f"calibration_{name}_rotation_error_deg"] = round(rotation_angle_deg(res.pose.rotation_tc, truth.rotation_tc), 4)
            calib_figures[f"calibration_{name}_rms_px"] = round(res.reprojection_rms_px, 3)
            calibs.append(res)
        spacing = fiber.length_m / (fiber.n_markers - 1)
        sensor = MultiViewMarkerSensor(cfg, calibs, spacing)
        motion = _SceneMotion(np.random.default_rng(args.seed), args.speed, fiber.length_m)
        errs = {"all": [], "interior": [], "two": [], "one": [], "filled": []}
        step_ms, cpu_ms, render_ms = [], [], []
        ordering_errors = lost = degraded = 0
        view_counts = np.zeros(3, dtype=int)  # marker-frames seen in 0 / 1 / 2 views
        dt = 0.1
        for k in range(args.frames):
            t = k * dt
            grippers, shape, hints = motion.step(t, dt)
            truth = fiber_markers(grippers[0], grippers[1], fiber.length_m, fiber.n_markers, shrink_to_fit=True, **shape)
            scene.set_state(truth, grippers, hints)
            r0 = time.perf_counter()
            frames = scene.render(t)
            render_ms.append((time.perf_counter() - r0) * 1e3)
            t0, c0 = time.perf_counter(), time.thread_time()
            kp = sensor.step(frames, grippers)
            step_ms.append((time.perf_counter() - t0) * 1e3)
            cpu_ms.append((time.thread_time() - c0) * 1e3)
            if kp.status == SensorStatus.LOST:
                lost += 1
                continue
            degraded += int(kp.status == SensorStatus.DEGRADED)
            err = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
            views = sensor.last_views_seen
            _add_errors(errs, err, views)
            view_counts += np.bincount(np.minimum(views, 2), minlength=3)
            seen = views > 0
            dist = np.linalg.norm(kp.positions_m[seen, None, :] - truth[None, :, :], axis=2)
            wrong = np.argmin(dist, axis=1) != np.nonzero(seen)[0]
            ordering_errors += int(np.sum(wrong & (err[seen] > 0.5e3 * fiber.marker_diameter_m)))
            if (k + 1) % 50 == 0:
                print(f"bench perception --cell dual: {k + 1}/{args.frames} frames", file=sys.stderr)
    finally:
        scene.close()
    out = {
        "cell": "dual",
        "scene": "synthetic",
        "views": list(cams.cameras),
        "fiber": fiber.name,
        "seed": args.seed,
        "frames": args.frames,
        **_error_figures(errs),
        "ordering_errors": ordering_errors,
        "marker_frames_two_views": int(view_counts[2]),
        "marker_frames_one_view": int(view_counts[1]),
        "marker_frames_no_view": int(view_counts[0]),
        "degraded_frames": degraded,
        "lost_frames": lost,
        **_timing_figures(step_ms, cpu_ms, render_ms),
        **calib_figures,
    }
    return out


# ------------------------------------------------------------------------------------------- on the two-arm rig (coiler.dual_rig_motion)
def run_dual(args: argparse.Namespace) -> dict:
    """`coiler bench perception --cell dual`: on the rig (default) or the synthetic scene (``--scene synthetic``)."""
    if getattr(args, "scene", "rig") == "synthetic":
        return run_synthetic(args)
    return run_rig(args)


def run_rig(args: argparse.Namespace) -> dict:
    """The multi-view sensor on the `DualArmRig`: calibrated in the rig, fed its rendered views, compared with its truth.

    Both arms follow `RigMotion` (seeded) by 500 Hz resolved-rate servo setpoints (`coiler.dual_rig_motion.arm_servo_command`);
    every 0.1 s all views are rendered (`capture_views`) and `step` is timed with the grippers' kinematic TCP positions.
    Errors are 3D (mm) against ``truth().keypoints_m``; ``per_marker_*`` and ``marker_views_*`` say which markers were
    hard and how often each view lost them (the diagnosis when an aim is missed).
    """
    from sim_rig.camera import load_camera_set

    if args.calibration:
        raise UsageError("--calibration: not used with --cell dual (every camera is calibrated from the board images)")
    if args.no_gripper_hint:
        raise UsageError("--no-gripper-hint: not supported with --cell dual (the grippers' TCPs order the markers)")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    cams = load_camera_set(getattr(args, "cameras", None))
    cfg = load_multiview_config(args.perception)
    from sim_rig.dual import DualArmRig  # after the config checks: importing pybullet prints a banner

    seeds = [args.seed + i for i in range(getattr(args, "seeds", 1) or 1)]
    with DualArmRig.from_names(fiber, camera_config=cams) as rig:
        rig.reset(seeds[0])
        sensor = make_dual_sensor(rig, cfg)
        calib_figures = {}
        for name, calib in zip(rig.camera_names, sensor.calibrations):
            centre_mm, angle_deg = pose_error(calib, cams.cameras[name])
            calib_figures[f"calibration_{name}_centre_error_mm"] = round(centre_mm, 3)
            calib_figures[f"calibration_{name}_rotation_error_deg"] = round(angle_deg, 4)
            calib_figures[f"calibration_{name}_rms_px"] = round(calib.reprojection_rms_px, 3)
        dt = 1.0 / rig.robots.arms[0].servo_hz
        n = fiber.n_markers
        errs = {"all": [], "interior": [], "two": [], "one": [], "filled": []}
        per_marker = [[] for _ in range(n)]
        views_per_marker = np.zeros((n, 3), dtype=int)
        seen_by_view = np.zeros((len(rig.camera_names), n), dtype=int)
        step_ms, cpu_ms, render_ms = [], [], []
        ordering_errors = lost = degraded = refused = 0
        worst_ordering: list[str] = []
        slipped: list[list[int]] = []
        per_frame = int(round(0.1 / dt))
        max_span = max_clamp = max_out_of_plane = max_tool_turn = 0.0
        for seed in seeds:
            rig.reset(seed)
            sensor.reset()
            tcp = [arm.tcp_transform() for arm in rig.arms]
            motion = RigMotion(np.random.default_rng(seed), [t[:3, 3] for t in tcp], [t[:3, :3] for t in tcp], fiber.length_m)
            start_rot = [t[:3, :3].copy() for t in tcp]
            k_servo = 0
            for k in range(args.frames):
                for _ in range(per_frame):
                    states = rig.joint_states()
                    cmds = [arm_servo_command(arm, s.positions_rad, tp, tr, dt)
                            for arm, s, (tp, tr) in zip(rig.arms, states, motion.targets(k_servo * dt))]
                    rig.command_arms(cmds)
                    rig.advance(dt)
                    k_servo += 1
                r0 = time.perf_counter()
                frames = rig.capture_views()
                render_ms.append((time.perf_counter() - r0) * 1e3)
                grippers = gripper_positions_m(rig)
                t0, c0 = time.perf_counter(), time.thread_time()
                kp = sensor.step(frames, grippers)
                step_ms.append((time.perf_counter() - t0) * 1e3)
                cpu_ms.append((time.thread_time() - c0) * 1e3)
                tr = rig.truth()
                truth = tr.keypoints_m
                max_span = max(max_span, float(np.linalg.norm(grippers[1] - grippers[0])) / fiber.length_m)
                max_clamp = max(max_clamp, max(tr.extra["clamp_errors_m"]))
                normal = np.cross(grippers[1] - grippers[0], [0.0, 0.0, 1.0])
                normal /= max(np.linalg.norm(normal), 1e-12)  # the fiber's plane at rest: vertical, through both grippers
                max_out_of_plane = max(max_out_of_plane, float(np.max(np.abs((truth - grippers[0]) @ normal))))
                for arm, r0 in zip(rig.arms, start_rot):
                    r_rel = arm.tcp_transform(rig.joint_states()[rig.arms.index(arm)].positions_rad)[:3, :3] @ r0.T
                    max_tool_turn = max(max_tool_turn, float(np.degrees(np.arccos(np.clip(0.5 * (np.trace(r_rel) - 1.0), -1.0, 1.0)))))
                if kp.status == SensorStatus.LOST:
                    lost += 1
                    continue
                degraded += int(kp.status == SensorStatus.DEGRADED)
                err = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
                views = sensor.last_views_seen
                _add_errors(errs, err, views)
                for m in range(n):
                    per_marker[m].append(float(err[m]))
                views_per_marker[np.arange(n), np.minimum(views, 2)] += 1
                seen_by_view += np.asarray(sensor.last_view_matches >= 0, dtype=int)
                seen = views > 0
                dist = np.linalg.norm(kp.positions_m[seen, None, :] - truth[None, :, :], axis=2)
                wrong = (np.argmin(dist, axis=1) != np.nonzero(seen)[0]) & (err[seen] > 0.5e3 * fiber.marker_diameter_m)
                ordering_errors += int(np.sum(wrong))
                if wrong.any() and len(worst_ordering) < 5:
                    worst_ordering.append(f"seed {seed} frame {k}: markers {np.nonzero(seen)[0][wrong].tolist()}")
                if (k + 1) % 50 == 0:
                    print(f"bench perception --cell dual: seed {seed}: {k + 1}/{args.frames} frames", file=sys.stderr)
            refused += rig.stats["refused_commands"]
            slipped.append(list(rig.slipped_arms()))
    frames_used = max(args.frames * len(seeds) - lost, 1)
    out = {
        "cell": "dual",
        "scene": "rig",
        "views": list(cams.cameras),
        "fiber": fiber.name,
        "seed": args.seed,
        "seeds": seeds,
        "frames": args.frames * len(seeds),
        "frames_per_seed": args.frames,
        **_error_figures(errs),
        "ordering_errors": ordering_errors,
        "ordering_error_examples": worst_ordering,
        "marker_frames_two_views": int(views_per_marker[:, 2].sum()),
        "marker_frames_one_view": int(views_per_marker[:, 1].sum()),
        "marker_frames_no_view": int(views_per_marker[:, 0].sum()),
        "per_marker_median_error_mm": [_percentile(e, 50, 2) for e in per_marker],
        "per_marker_p95_error_mm": [_percentile(e, 95, 2) for e in per_marker],
        "per_marker_two_view_fraction": [round(float(c) / frames_used, 3) for c in views_per_marker[:, 2]],
        **{f"per_marker_seen_fraction_{name}": [round(float(c) / frames_used, 3) for c in seen_by_view[v]]
           for v, name in enumerate(cams.cameras)},
        "degraded_frames": degraded,
        "lost_frames": lost,
        **_timing_figures(step_ms, cpu_ms, render_ms),
        "max_gripper_distance_fraction": round(max_span, 3),
        "max_out_of_plane_mm": round(1e3 * max_out_of_plane, 1),
        "max_tool_rotation_deg": round(max_tool_turn, 1),
        "max_clamp_error_mm": round(1e3 * max_clamp, 3),
        "slipped_arms_per_seed": slipped,
        "refused_commands": refused,
        **calib_figures,
    }
    return out
