"""`coiler make-task`: make a feasible task by driving the rig along a gripper path and storing the resulting shape.

The rig is reset with nominal fiber parameters and the task's initial layout; the gripper visits the waypoints (x, y, yaw
in the table frame), holds still for ``--settle`` seconds, and the true keypoints become the target. The path, the
command and the rig's seed are written into the task file, so the target can be remade.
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


def _waypoints(text: str) -> list[tuple[float, float, float]]:
    out = []
    for chunk in text.split(";"):
        parts = [p for p in chunk.replace(",", " ").split() if p]
        if not parts:
            continue
        if len(parts) != 3:
            raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected 'x y yaw' (m, m, rad)")
        try:
            out.append(tuple(float(v) for v in parts))
        except ValueError:
            raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected numbers") from None
        if not all(math.isfinite(v) for v in out[-1]):
            raise ConfigError(f"--path: waypoint '{chunk.strip()}': expected finite numbers (no NaN/inf)")
    if not out:
        raise ConfigError("--path: expected at least one waypoint 'x y yaw; x y yaw; ...'")
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--name", required=True, help="task name")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber name or YAML path")
    parser.add_argument("--path", required=True, help="gripper waypoints 'x y yaw; ...' (m, m, rad, table frame)")
    parser.add_argument("--curvature", type=float_range(), default=4.0, help="initial arc curvature (1/m)")
    parser.add_argument("--jitter", type=float_range(), default=0.25, help="seeded initial curvature perturbation of trials (1/m)")
    parser.add_argument("--settle", type=float_range(0.0, 60.0, unit="s"), default=2.0, help="hold time after the last waypoint (s), [0, 60]")
    parser.add_argument("--description", default="")
    parser.add_argument("--tolerance", type=float_range(), default=0.01, help="success tolerance (m)")
    parser.add_argument("--time-limit", type=float_range(), default=30.0, help="time limit (s)")
    parser.add_argument("--out", type=out_file(".yaml", ".yml"), default=None, help="output file (default configs/tasks/<name>.yaml)")


def run(args: argparse.Namespace) -> dict:
    from coiler.core.ur5 import UR5Kinematics
    from coiler.loop import LoopConfig
    from coiler.path_driver import PathDriver
    from coiler.tasks import TaskConfig
    from controllers.config import MotionConfig
    from controllers.motion import TwistMotion

    path = _waypoints(args.path)
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", args.name):
        raise ConfigError(f"--name: expected letters, digits, '_', '-', '.' (it names the file), got {args.name!r}")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    out = args.out or check_writable_file(config_root() / "tasks" / f"{args.name}.yaml", "task file")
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
    header = f"# {args.name}: {args.description}\n# Target made by driving the rig along recorded_path (see made_by); do not edit target_m by hand.\n"
    out.write_text(header + yaml.safe_dump(body, sort_keys=False, default_flow_style=None))
    return {"task_file": str(out), "target_span_m": float(np.ptp(target, axis=0).max()), "max_joint_gap_mm": gap * 1e3}


def _body(args: argparse.Namespace, path: list[tuple[float, float, float]], target: np.ndarray) -> dict:
    """The task file's fields (see `coiler.tasks.TaskConfig`)."""
    return {
        "name": args.name,
        "description": args.description,
        "fiber": args.fiber,
        "dimension": 2,
        "initial": {"curvature_1_m": args.curvature, "curvature_jitter_1_m": args.jitter},
        "target_m": target.tolist(),
        "tolerance_m": args.tolerance,
        "hold_s": 1.0,
        "time_limit_s": args.time_limit,
        "randomize_fiber": True,
        "recorded_path": [{"x_m": x, "y_m": y, "yaw_rad": yaw} for x, y, yaw in path],
        "made_by": "coiler make-task " + " ".join(shlex.quote(a) for a in sys.argv[2:]),
    }
