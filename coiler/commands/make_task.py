"""`coiler make-task`: make a feasible task by driving the rig along a gripper path and storing the resulting shape.

The rig is reset with nominal fiber parameters and the task's initial layout; the gripper visits the waypoints, holds
still for ``--settle`` seconds, and the true keypoints become the target. The path, the command and the rig's seed are
written into the task file, so the target can be remade.

- planar cell (default): waypoints ``x y yaw`` (m, m, rad, table frame) of the one gripper.
- ``--cell dual``: the two-arm cell; waypoints ``x y z rx ry rz | x y z rx ry rz`` — both grippers' positions (m) and
  rotation vectors (rad, table frame, applied to each tool's orientation at reset), arm 0 first — driven in lockstep
  (`coiler.dual_path.DualPathDriver`, through the dual motion generator). The initial layout is the hanging arc of
  ``--span`` / ``--hold-height`` / ``--span-center``. A waypoint an arm cannot reach (IK), or a path that would
  overstretch the fiber (grippers beyond 0.97 L apart), take a TCP under the table, make the arms' links touch, make
  the rig refuse a command, or pull the fiber out of a gripper: one line, exit 2.
"""

from __future__ import annotations

import argparse
import math
import re
import shlex
import sys

import numpy as np
import yaml

from coiler.core.checks import check_writable_file, float_range, out_file
from coiler.core.config import config_root, load, load_named, validate
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig


def _numbers(chunk: str, count: int, expected: str) -> list[float]:
    """One waypoint's ``count`` finite numbers (``|`` and ``,`` separate like spaces); else a one-line `ConfigError`."""
    parts = [p for p in chunk.replace("|", " ").replace(",", " ").split() if p]
    if len(parts) != count:
        raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected {expected}")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected finite numbers (no NaN/inf)")
    return values


def _chunks(text: str, example: str) -> list[str]:
    chunks = [c for c in text.split(";") if c.replace(",", " ").split()]
    if not chunks:
        raise ConfigError(f"--path: expected at least one waypoint '{example}; ...'")
    return chunks


def _waypoints(text: str) -> list[tuple[float, float, float]]:
    return [tuple(_numbers(c, 3, "'x y yaw' (m, m, rad)")) for c in _chunks(text, "x y yaw; x y yaw")]


Pose6 = tuple[tuple[float, float, float], tuple[float, float, float]]


def _dual_waypoints(text: str) -> list[tuple[Pose6, Pose6]]:
    """``x y z rx ry rz | x y z rx ry rz; ...`` (arm 0 | arm 1) → per waypoint both (position m, rotation vector rad)."""
    expected = "'x y z rx ry rz | x y z rx ry rz' (arm 0 | arm 1: m, rad, table frame)"
    out = []
    for chunk in _chunks(text, "x y z rx ry rz | x y z rx ry rz"):
        if chunk.count("|") != 1:
            raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected {expected}")
        v = _numbers(chunk, 12, expected)
        out.append(((tuple(v[0:3]), tuple(v[3:6])), (tuple(v[6:9]), tuple(v[9:12]))))
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--name", required=True, help="task name")
    parser.add_argument("--cell", choices=("planar", "dual"), default="planar",
                        help="planar: one arm, fiber on the table; dual: two arms holding the fiber in the air")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber name or YAML path")
    parser.add_argument("--path", required=True, help="gripper waypoints: planar 'x y yaw; ...' (m, m, rad); dual "
                        "'x y z rx ry rz | x y z rx ry rz; ...' (arm 0 | arm 1: m, rotation vector rad; table frame)")
    parser.add_argument("--curvature", type=float_range(), default=4.0, help="initial arc curvature (1/m)")
    parser.add_argument("--jitter", type=float_range(), default=0.25, help="seeded initial curvature perturbation of trials (1/m)")
    parser.add_argument("--settle", type=float_range(0.0, 60.0, unit="s"), default=2.0, help="hold time after the last waypoint (s), [0, 60]")
    parser.add_argument("--description", default="")
    parser.add_argument("--tolerance", type=float_range(), default=0.01, help="success tolerance (m)")
    parser.add_argument("--time-limit", type=float_range(), default=30.0, help="time limit (s)")
    parser.add_argument("--out", type=out_file(".yaml", ".yml"), default=None, help="output file (default configs/tasks/<name>.yaml)")
    parser.add_argument("--span", type=float_range(0.05, 1.2, unit="m"), default=0.40, help="dual: grip points' distance at reset (m)")
    parser.add_argument("--hold-height", type=float_range(0.05, 0.9, unit="m"), default=0.40, help="dual: grip height at reset (m)")
    parser.add_argument("--span-center", type=float_range(-2.0, 2.0, unit="m"), nargs=2, default=(0.0, 0.3), metavar=("X", "Y"),
                        help="dual: midpoint of the grip points at reset (m)")
    parser.add_argument("--position-jitter", type=float_range(0.0, 0.05, unit="m"), default=0.01,
                        help="dual: seeded grip-point offset of trials per axis, at most (m)")
    parser.add_argument("--orientation-jitter", type=float_range(0.0, 0.5, unit="rad"), default=0.05,
                        help="dual: seeded tool rotation of trials, at most (rad)")


def run(args: argparse.Namespace) -> dict:
    if getattr(args, "cell", "planar") == "dual":
        return _run_dual(args)
    if any(ch in args.path for ch in "|"):
        raise ConfigError("--path: 'x y z rx ry rz | ...' is a two-arm path: add --cell dual (the planar cell takes 'x y yaw; ...')")
    from coiler.core.ur5 import UR5Kinematics
    from coiler.loop import LoopConfig
    from coiler.path_driver import PathDriver
    from coiler.tasks import TaskConfig
    from controllers.config import MotionConfig
    from controllers.motion import TwistMotion

    path = _waypoints(args.path)
    fiber, out = _fiber_and_out(args)
    # Every task field is checked before the rig moves (a placeholder target of the fiber's marker count).
    validate(TaskConfig, _body(args, path, np.zeros((fiber.n_markers, 2))), "make-task arguments")
    from sim_rig.rig import SimRig, load_rig_config  # after the checks: importing pybullet prints a banner

    base = load_rig_config(None)
    rig_cfg = base.model_copy(update={"randomize": False,
                                      "initial_layout": base.initial_layout.model_copy(update={"curvature_1_m": args.curvature})})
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
        driver.hold(args.settle)
        truth = rig.truth()
        gap = rig.fiber.max_joint_gap_m()
    finally:
        rig.close()
    target = np.round(truth.keypoints_m[:, :2], 5)
    body = _body(args, path, target)
    validate(TaskConfig, body, str(out))
    _write_task(out, body, f"# {args.name}: {args.description}\n# Target made by driving the rig along recorded_path (see made_by); "
                "do not edit target_m by hand.\n")
    return {"task_file": str(out), "target_span_m": float(np.ptp(target, axis=0).max()), "max_joint_gap_mm": gap * 1e3}


def _fiber_and_out(args: argparse.Namespace):
    """The task name checked (it names the file), the fiber loaded and the output file checked writable."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", args.name):
        raise ConfigError(f"--name: expected letters, digits, '_', '-', '.' (it names the file), got {args.name!r}")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    return fiber, args.out or check_writable_file(config_root() / "tasks" / f"{args.name}.yaml", "task file")


def _fields(args: argparse.Namespace, cell: dict, initial: dict, target: np.ndarray, recorded_path: list) -> dict:
    """A task file's fields (see `coiler.tasks.TaskConfig`); ``cell``: its cell/dimension keys."""
    return {
        "name": args.name,
        "description": args.description,
        "fiber": args.fiber,
        **cell,
        "initial": initial,
        "target_m": target.tolist(),
        "tolerance_m": args.tolerance,
        "hold_s": 1.0,
        "time_limit_s": args.time_limit,
        "randomize_fiber": True,
        "recorded_path": recorded_path,
        "made_by": "coiler make-task " + " ".join(shlex.quote(a) for a in sys.argv[2:]),
    }


def _write_task(out, body: dict, header: str) -> None:
    out.write_text(header + yaml.safe_dump(body, sort_keys=False, default_flow_style=None))


def _body(args: argparse.Namespace, path: list[tuple[float, float, float]], target: np.ndarray) -> dict:
    """The planar task file's fields."""
    return _fields(args, {"dimension": 2}, {"curvature_1_m": args.curvature, "curvature_jitter_1_m": args.jitter}, target,
                   [{"x_m": x, "y_m": y, "yaw_rad": yaw} for x, y, yaw in path])


def _dual_body(args: argparse.Namespace, path: list[tuple[Pose6, Pose6]], target: np.ndarray) -> dict:
    """The two-arm task file's fields."""
    initial = {"span_m": args.span, "hold_height_m": args.hold_height, "span_center_m": list(args.span_center),
               "position_jitter_m": args.position_jitter, "orientation_jitter_rad": args.orientation_jitter}
    return _fields(args, {"cell": "dual", "dimension": 3}, initial, target,
                   [{"arms": [{"position_m": list(p), "rotation_rad": list(r)} for p, r in wp]} for wp in path])


def _run_dual(args: argparse.Namespace) -> dict:
    """Drive both grippers of the two-arm cell along the 6-DOF path; the settled true keypoints become the target."""
    from coiler.core.geometry import matrix_quat, rotvec_matrix
    from coiler.dual_path import DualPathDriver
    from coiler.loop import LoopConfig
    from coiler.tasks import TaskConfig
    from controllers.config import MotionConfig
    from controllers.dual_motion import DualTwistMotion

    path = _dual_waypoints(args.path)
    fiber, out = _fiber_and_out(args)
    placeholder = validate(TaskConfig, _dual_body(args, path, np.zeros((fiber.n_markers, 3))), "make-task arguments")
    lo, hi = np.asarray(placeholder.workspace_min_m), np.asarray(placeholder.workspace_max_m)
    reach = 0.97 * fiber.length_m
    for k, wp in enumerate(path):  # what can be judged before the rig moves
        pos = np.array([p for p, _ in wp])
        for i, p in enumerate(pos):
            if np.any(p < lo) or np.any(p > hi):
                raise ConfigError(f"--path: waypoint {k + 1}: arm {i} at {tuple(p)} m is outside the cell's gripper box "
                                  f"{tuple(lo)} .. {tuple(hi)} m")
        d = float(np.linalg.norm(pos[1] - pos[0]))
        if d > reach:
            raise ConfigError(f"--path: waypoint {k + 1}: the grippers {d:.3f} m apart would overstretch the fiber "
                              f"(at most 0.97 L = {reach:.3f} m)")
    if not args.span < 0.97 * fiber.length_m:
        raise ConfigError(f"--span: {args.span} m must be shorter than 0.97 x the fiber length ({reach:.3f} m)")
    from sim_rig.dual import DualArmRig
    from sim_rig.dual_config import load_dual_rig_config  # after the checks: importing pybullet prints a banner

    base = load_dual_rig_config(None)
    rig_cfg = base.model_copy(update={"randomize": False, "span_m": args.span, "hold_height_m": args.hold_height,
                                      "span_center_m": tuple(args.span_center)})
    rig = DualArmRig.from_names(fiber=fiber, rig_config=rig_cfg)
    try:
        rig.reset(0)
        motion = DualTwistMotion(rig.robots.arms, load(MotionConfig, config_root() / "controllers" / "motion.yaml"))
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
        driver.hold(args.settle, where="--settle")
        _check_held(rig, "--settle")
        truth = rig.truth()
        gap = rig.fiber.max_joint_gap_m()
    finally:
        rig.close()
    target = np.round(truth.keypoints_m, 5)
    body = _dual_body(args, path, target)
    validate(TaskConfig, body, str(out))
    _write_task(out, body, f"# {args.name}: {args.description}\n# Target made by driving both grippers of the two-arm cell "
                "along recorded_path (see made_by); do not edit target_m by hand.\n")
    return {"task_file": str(out), "cell": "dual", "target_span_m": float(np.ptp(target, axis=0).max()),
            "target_height_range_m": float(np.ptp(target[:, 2])), "max_joint_gap_mm": gap * 1e3,
            "self_clearance_mm": float(truth.extra.get("self_clearance_m", float("nan"))) * 1e3}


def _check_held(rig, where: str) -> None:
    """The fiber still in both grippers (the rig's clamp errors): else the path overstretched it."""
    slipped = rig.slipped_arms()
    if slipped:
        raise ConfigError(f"{where}: the fiber slipped out of gripper {', '.join(map(str, slipped))} (the path pulls it too hard)")
