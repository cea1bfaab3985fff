"""Making a feasible task: drive the rig along a gripper path, let the fiber settle, and store its true keypoints as
the target (`coiler make-task` parses its arguments and calls these).

- planar cell: waypoints (x, y, yaw) (m, m, rad, table frame) of the one gripper, driven by `coiler.path_driver`.
- two-arm cell: per waypoint both grippers' (position m, rotation vector rad; table frame, applied to each tool's
  orientation at reset), driven in lockstep by `coiler.dual_path.DualPathDriver`; a waypoint an arm cannot reach (IK),
  outside the cell's gripper box, or one that would overstretch the fiber, is refused before the rig moves.

The rig is reset with nominal fiber parameters and seed 0, so the target can be remade from the path stored in the file.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError
from coiler.core.geometry import matrix_quat, rotvec_matrix
from coiler.core.reel import ReelConfig
from coiler.core.schemas import FiberConfig
from coiler.core.ur5 import UR5Kinematics
from coiler.dual_path import DualPathDriver
from coiler.loop import LoopConfig
from coiler.path_driver import PathDriver
from coiler.reel_metrics import wrap_state
from controllers.config import MotionConfig
from controllers.motion import LockstepMotion, TwistMotion

Pose6 = tuple[tuple[float, float, float], tuple[float, float, float]]
PlanarPath = list[tuple[float, float, float]]
DualPath = list[tuple[Pose6, Pose6]]
DUAL_REACH_FRACTION = 0.97  # the grippers of a two-arm path stay at most this fraction of the fiber length apart


@dataclass(frozen=True)
class TaskHeader:
    """The fields of a task file that are neither cell nor path: what `coiler make-task` was told."""

    name: str
    description: str
    fiber: str
    tolerance_m: float
    time_limit_s: float
    made_by: str


@dataclass(frozen=True)
class DualStart:
    """The two-arm cell's hanging start: grip points' distance, height and midpoint at reset, and the trials' seeded
    start jitter bounds."""

    span_m: float
    hold_height_m: float
    span_center_m: tuple[float, float]
    position_jitter_m: float
    orientation_jitter_rad: float


def _fields(head: TaskHeader, cell: dict, initial: dict, target: np.ndarray, recorded_path: list) -> dict:
    """A task file's fields (see `coiler.tasks.TaskConfig`); ``cell``: its cell/dimension keys."""
    return {
        "name": head.name,
        "description": head.description,
        "fiber": head.fiber,
        **cell,
        "initial": initial,
        "target_m": target.tolist(),
        "tolerance_m": head.tolerance_m,
        "hold_s": 1.0,
        "time_limit_s": head.time_limit_s,
        "randomize_fiber": True,
        "recorded_path": recorded_path,
        "made_by": head.made_by,
    }


def planar_body(head: TaskHeader, path: PlanarPath, curvature_1_m: float, jitter_1_m: float, target: np.ndarray,
                reel: dict | None = None) -> dict:
    """The planar task file's fields (``reel``: a reel task's ``reel`` and ``wrap_target_rad`` fields)."""
    return {**_fields(head, {"dimension": 2}, {"curvature_1_m": curvature_1_m, "curvature_jitter_1_m": jitter_1_m}, target,
                      [{"x_m": x, "y_m": y, "yaw_rad": yaw} for x, y, yaw in path]), **(reel or {})}


def dual_body(head: TaskHeader, path: DualPath, start: DualStart, target: np.ndarray) -> dict:
    """The two-arm task file's fields."""
    initial = {"span_m": start.span_m, "hold_height_m": start.hold_height_m, "span_center_m": list(start.span_center_m),
               "position_jitter_m": start.position_jitter_m, "orientation_jitter_rad": start.orientation_jitter_rad}
    return _fields(head, {"cell": "dual", "dimension": 3}, initial, target,
                   [{"arms": [{"position_m": list(p), "rotation_rad": list(r)} for p, r in wp]} for wp in path])


def write_task(out: Path, body: dict, header: str) -> None:
    """The task file: a comment header, then the fields as YAML (in the order given)."""
    Path(out).write_text(header + yaml.safe_dump(body, sort_keys=False, default_flow_style=None))


def drive_planar(fiber: FiberConfig, path: PlanarPath, curvature_1_m: float, settle_s: float, reel: ReelConfig | None = None,
                 wrap_target_rad: float | None = None) -> tuple[np.ndarray, float, dict]:
    """Drive the one gripper along ``path`` from the arc of ``curvature_1_m`` (with ``reel`` on the table), hold
    ``settle_s``; returns the settled true keypoints (N, 2) rounded to 10 µm (the target), the fiber's largest joint gap
    (m) and, with a reel, the winding reached (`coiler.reel_metrics`)."""
    from sim_rig.reel import with_reel  # pybullet prints a banner on import: only once the rig is built
    from sim_rig.rig import SimRig, load_rig_config

    base = load_rig_config(None)
    rig_cfg = with_reel(base.model_copy(update={"randomize": False, "initial_layout": base.initial_layout.model_copy(
        update={"curvature_1_m": curvature_1_m})}), reel)
    rig = SimRig.from_names(fiber=fiber, rig_config=rig_cfg)
    try:
        rig.reset(0)
        motion = TwistMotion(rig.robot_config, load(MotionConfig, config_root() / "controllers" / "motion.yaml"))
        motion.reset(rig.joint_state())
        tick_hz = load(LoopConfig, config_root() / "loop.yaml").tick_hz  # drive the path at the loop's rate
        driver = PathDriver(rig, motion, UR5Kinematics(rig.robot_config).tcp_pose, rig.robot_config.servo_hz, tick_hz)
        for i, (x, y, yaw) in enumerate(path):
            print(f"make-task: waypoint {i + 1}/{len(path)} ({x:.3f}, {y:.3f}, {yaw:.2f})", file=sys.stderr)
            if not driver.go_to(x, y, yaw):
                raise ConfigError(f"--path: waypoint {i + 1} ({x}, {y}, {yaw}) not reached within 60 s")
        driver.hold(settle_s)
        truth = rig.truth()
        gap = rig.fiber.max_joint_gap_m()
    finally:
        rig.close()
    extra = {}
    if reel is not None:
        st = wrap_state(truth.fiber_nodes_m, reel, 0.5 * fiber.diameter_m)
        extra = {"wrap_deg": math.degrees(st.wrap_rad), "wrap_error_deg": math.degrees(abs(st.wrap_rad - wrap_target_rad)),
                 "contact_fraction": st.contact_fraction, "min_bend_radius_mm": st.min_bend_radius_m * 1e3}
    return np.round(truth.keypoints_m[:, :2], 5), gap, extra


def check_dual_path(path: DualPath, fiber: FiberConfig, box_min_m: np.ndarray, box_max_m: np.ndarray, span_m: float) -> None:
    """What can be judged before the rig moves: every waypoint inside the cell's gripper box, the grippers never more
    than `DUAL_REACH_FRACTION` · L apart, the start span shorter than that (one-line `ConfigError` if not)."""
    lo, hi = np.asarray(box_min_m, float), np.asarray(box_max_m, float)
    reach = DUAL_REACH_FRACTION * fiber.length_m
    for k, wp in enumerate(path):
        pos = np.array([p for p, _ in wp])
        for i, p in enumerate(pos):
            if np.any(p < lo) or np.any(p > hi):
                raise ConfigError(f"--path: waypoint {k + 1}: arm {i} at {tuple(p)} m is outside the cell's gripper box "
                                  f"{tuple(lo)} .. {tuple(hi)} m")
        d = float(np.linalg.norm(pos[1] - pos[0]))
        if d > reach:
            raise ConfigError(f"--path: waypoint {k + 1}: the grippers {d:.3f} m apart would overstretch the fiber "
                              f"(at most 0.97 L = {reach:.3f} m)")
    if not span_m < reach:
        raise ConfigError(f"--span: {span_m} m must be shorter than 0.97 x the fiber length ({reach:.3f} m)")


def drive_dual(fiber: FiberConfig, path: DualPath, start: DualStart, settle_s: float):
    """Drive both grippers of the two-arm cell along the 6-DOF ``path`` (each waypoint checked reachable by IK first),
    hold ``settle_s``; returns the settled `Truth` and the fiber's largest joint gap (m)."""
    from sim_rig.dual import DualArmRig  # pybullet prints a banner on import: only once the rig is built
    from sim_rig.dual_config import load_dual_rig_config

    base = load_dual_rig_config(None)
    rig_cfg = base.model_copy(update={"randomize": False, "span_m": start.span_m, "hold_height_m": start.hold_height_m,
                                      "span_center_m": tuple(start.span_center_m)})
    rig = DualArmRig.from_names(fiber=fiber, rig_config=rig_cfg)
    try:
        rig.reset(0)
        motion = LockstepMotion(rig.robots.arms, load(MotionConfig, config_root() / "controllers" / "motion.yaml"))
        motion.reset(rig.joint_states())
        kins = motion.kinematics
        start_R = [k.tcp_pose(js.positions_rad)[:3, :3] for k, js in zip(kins, rig.joint_states())]
        targets = [[(np.asarray(p, float), rotvec_matrix(r) @ R0) for (p, r), R0 in zip(wp, start_R)] for wp in path]
        for k, wp in enumerate(targets):  # reachability (IK) before driving
            for i, ((p, R), arm) in enumerate(zip(wp, rig.arms)):
                q, pos_err, rot_err = arm.solve_ik(p, matrix_quat(R))
                if not (pos_err <= 1e-3 and rot_err <= 0.01 and arm.within_limits(q)):
                    raise ConfigError(f"--path: waypoint {k + 1}: arm {i} cannot reach {tuple(float(v) for v in p)} m with "
                                      f"that orientation (IK error {pos_err * 1e3:.1f} mm, {math.degrees(rot_err):.1f} deg)")
        tick_hz = load(LoopConfig, config_root() / "loop.yaml").tick_hz  # drive the path at the loop's rate
        driver = DualPathDriver(rig, motion, kins, rig.robots.arms[0].servo_hz, tick_hz, fiber.length_m)
        for k, wp in enumerate(targets):
            print(f"make-task: waypoint {k + 1}/{len(targets)}", file=sys.stderr)
            driver.go_to(wp, where=f"--path: waypoint {k + 1}")
            _check_held(rig, f"--path: waypoint {k + 1}")
        driver.hold(settle_s, where="--settle")
        _check_held(rig, "--settle")
        truth = rig.truth()
        gap = rig.fiber.max_joint_gap_m()
    finally:
        rig.close()
    return truth, gap


def _check_held(rig, where: str) -> None:
    """The fiber still in both grippers (the rig's clamp errors): else the path overstretched it."""
    slipped = rig.slipped_arms()
    if slipped:
        raise ConfigError(f"{where}: the fiber slipped out of gripper {', '.join(map(str, slipped))} (the path pulls it too hard)")
