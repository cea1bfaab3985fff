"""`coiler bench perception --cell dual`: 3D keypoint accuracy, identity and speed of `MultiViewMarkerSensor`.

The two-arm rig is not part of this bench yet: the scene is synthetic (``"scene": "synthetic"`` in the output) —
`coiler.bench.dual_scene.DualScene`, the fiber's beads on a known 3D curve of the fiber's length between two gripper
TCPs, rendered by the cell's two cameras (configs/cameras_dual.yaml) with TinyRenderer. Procedure (seeded;
deterministic apart from the timings): calibrate both cameras from the ChArUco board images as `coiler calibrate`
does, then for ``--frames`` 10 Hz ticks move the grippers toward seeded random waypoints (≤ ``--speed``), vary the
hanging arc's sideways bend and an out-of-plane coil turn, swing each arm's elbow between "up" (over the fiber in the
overhead view) and "toward the oblique camera" (in front of the fiber in that view), render both views, time
`MultiViewMarkerSensor.step` on them and compare with the curve's markers.

Figures (3D errors, mm): ``median_error_mm`` / ``p95_error_mm`` over every marker of every frame that is not
``lost`` (the two end markers, hidden in their grippers, are placed at the grippers' TCPs, where they are in this
scene: ``interior_*`` leaves them out); ``two_view_*``, ``one_view_*``, ``filled_*`` split the markers by how many
views saw them. ``ordering_errors``: (frame, marker) pairs, marker seen, nearer another marker's truth than its own and
more than a bead radius from its own. ``ms_per_frame_*``: wall time of one `step` (both views: detection,
assignment, triangulation, fill-in); ``cpu_ms_*``: the thread's CPU time (not inflated by other load);
``render_ms_median``: rendering both views (not part of the sensor).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from coiler.core.errors import UsageError
from coiler.core.types import SensorStatus


def _percentile(values, q: float, digits: int = 3) -> float | None:
    """The q-th percentile rounded, or None (JSON null) when there are no values (e.g. no marker was filled in)."""
    a = np.asarray(values, dtype=float)
    return round(float(np.percentile(a, q)), digits) if a.size else None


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


def run(args: argparse.Namespace) -> dict:
    from coiler.bench.dual_scene import DualScene, fiber_markers
    from coiler.core.config import load_named
    from coiler.core.schemas import FiberConfig
    from perception.calibration import estimate_camera_pose
    from perception.camera_model import CameraPose, Intrinsics, rotation_angle_deg
    from perception.multiview import MultiViewMarkerSensor
    from perception.multiview_config import load_camera_set, load_multiview_config

    if args.calibration:
        raise UsageError("--calibration: not used with --cell dual (both cameras are calibrated from the board images)")
    if args.no_gripper_hint:
        raise UsageError("--no-gripper-hint: not supported with --cell dual (the grippers' TCPs order the markers)")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    cams = load_camera_set(getattr(args, "cameras", None))
    cfg = load_multiview_config(args.perception)
    cfg = cfg.model_copy(update={"tracking": cfg.tracking.model_copy(update={"n_markers": fiber.n_markers})})
    scene = DualScene(cams.cameras, fiber.n_markers, bead_diameter_m=fiber.marker_diameter_m)
    try:
        calibs, calib_figures = [], {}
        for (name, cam), images in zip(cams.cameras.items(), scene.board_images(cams.calibration)):
            res = estimate_camera_pose(images, Intrinsics.from_camera_config(cam), cams.calibration)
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
            errs["all"].extend(err.tolist())
            errs["interior"].extend(err[1:-1].tolist())
            errs["two"].extend(err[views >= 2].tolist())
            errs["one"].extend(err[views == 1].tolist())
            errs["filled"].extend(err[1:-1][views[1:-1] == 0].tolist())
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
        "median_error_mm": _percentile(errs["all"], 50, 3),
        "p95_error_mm": _percentile(errs["all"], 95, 3),
    }
    for key, name in (("interior", "interior"), ("two", "two_view"), ("one", "one_view"), ("filled", "filled")):
        out[f"{name}_median_error_mm"] = _percentile(errs[key], 50, 3)
        out[f"{name}_p95_error_mm"] = _percentile(errs[key], 95, 3)
    out.update({
        "ordering_errors": ordering_errors,
        "marker_frames_two_views": int(view_counts[2]),
        "marker_frames_one_view": int(view_counts[1]),
        "marker_frames_no_view": int(view_counts[0]),
        "degraded_frames": degraded,
        "lost_frames": lost,
        "ms_per_frame_median": _percentile(step_ms, 50, 3),
        "ms_per_frame_p95": _percentile(step_ms, 95, 3),
        "cpu_ms_per_frame_median": _percentile(cpu_ms, 50, 3),
        "cpu_ms_per_frame_p95": _percentile(cpu_ms, 95, 3),
        "render_ms_median": _percentile(render_ms, 50, 2),
        **calib_figures,
    })
    return out
