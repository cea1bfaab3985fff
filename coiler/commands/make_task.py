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

from coiler.core.checks import check_writable_file, float_range, out_file
from coiler.core.config import config_root, load_named, validate
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig
from coiler.task_maker import DualPath, DualStart, PlanarPath, TaskHeader, check_dual_path, drive_dual, drive_planar, dual_body, planar_body, write_task
from coiler.tasks import Task, TaskConfig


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


def _waypoints(text: str) -> PlanarPath:
    return [tuple(_numbers(c, 3, "'x y yaw' (m, m, rad)")) for c in _chunks(text, "x y yaw; x y yaw")]


def _dual_waypoints(text: str) -> DualPath:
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
    parser.add_argument("--reel", default=None, metavar="'X Y RADIUS [HEIGHT [FRICTION]]'",
                        help="planar: a reel on the table (m; height default 0.03 m, fiber-reel friction 0.3); needs --wrap")
    parser.add_argument("--wrap", type=float_range(0.0, 8.0 * math.pi, unit="rad"), default=None,
                        help="planar, with --reel: the task's target wrap angle (rad)")
    parser.add_argument("--orientation-jitter", type=float_range(0.0, 0.5, unit="rad"), default=0.05,
                        help="dual: seeded tool rotation of trials, at most (rad)")


def run(args: argparse.Namespace) -> dict:
    if getattr(args, "cell", "planar") == "dual":
        return _run_dual(args)
    if any(ch in args.path for ch in "|"):
        raise ConfigError("--path: 'x y z rx ry rz | ...' is a two-arm path: add --cell dual (the planar cell takes 'x y yaw; ...')")
    path = _waypoints(args.path)
    fiber, out = _fiber_and_out(args)
    reel = _reel(args)
    body = lambda target: planar_body(_header(args), path, args.curvature, args.jitter, target, reel)  # noqa: E731
    # Every task field is checked before the rig moves (a placeholder target of the fiber's marker count).
    placeholder = validate(TaskConfig, body(np.zeros((fiber.n_markers, 2))), "make-task arguments")
    if reel is not None:  # the reel's placement, radius and reach (one-line errors) before the rig moves
        Task(placeholder, fiber, "make-task arguments")
    target, gap, extra = drive_planar(fiber, path, args.curvature, args.settle, placeholder.reel, placeholder.wrap_target_rad)
    validate(TaskConfig, body(target), str(out))
    write_task(out, body(target), f"# {args.name}: {args.description}\n# Target made by driving the rig along recorded_path (see made_by); "
               "do not edit target_m by hand.\n")
    return {"task_file": str(out), "target_span_m": float(np.ptp(target, axis=0).max()), "max_joint_gap_mm": gap * 1e3, **extra}


def _reel(args: argparse.Namespace) -> dict | None:
    """--reel 'X Y RADIUS [HEIGHT [FRICTION]]' and --wrap as the task's reel fields (None without a reel)."""
    if args.reel is None:
        if args.wrap is not None:
            raise ConfigError("--wrap: a wrap angle needs a reel (--reel 'X Y RADIUS')")
        return None
    if args.wrap is None:
        raise ConfigError("--reel: a reel task needs its target wrap angle (--wrap RAD)")
    v = [p for p in args.reel.replace(",", " ").split() if p]
    try:
        nums = [float(x) for x in v]
    except ValueError:
        raise ConfigError(f"--reel: expected 'X Y RADIUS [HEIGHT [FRICTION]]' (numbers), got {args.reel!r}") from None
    if not 3 <= len(nums) <= 5:
        raise ConfigError(f"--reel: expected 'X Y RADIUS [HEIGHT [FRICTION]]' (3 to 5 numbers), got {args.reel!r}")
    reel = {"center_m": nums[:2], "radius_m": nums[2]}
    reel.update(dict(zip(("height_m", "friction"), nums[3:])))
    return {"reel": reel, "wrap_target_rad": args.wrap}


def _fiber_and_out(args: argparse.Namespace):
    """The task name checked (it names the file), the fiber loaded and the output file checked writable."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", args.name):
        raise ConfigError(f"--name: expected letters, digits, '_', '-', '.' (it names the file), got {args.name!r}")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    return fiber, args.out or check_writable_file(config_root() / "tasks" / f"{args.name}.yaml", "task file")


def _header(args: argparse.Namespace) -> TaskHeader:
    return TaskHeader(args.name, args.description, args.fiber, args.tolerance, args.time_limit,
                      "coiler make-task " + " ".join(shlex.quote(a) for a in sys.argv[2:]))


def _run_dual(args: argparse.Namespace) -> dict:
    """Drive both grippers of the two-arm cell along the 6-DOF path; the settled true keypoints become the target."""
    path = _dual_waypoints(args.path)
    fiber, out = _fiber_and_out(args)
    start = DualStart(args.span, args.hold_height, tuple(args.span_center), args.position_jitter, args.orientation_jitter)
    body = lambda target: dual_body(_header(args), path, start, target)  # noqa: E731
    placeholder = validate(TaskConfig, body(np.zeros((fiber.n_markers, 3))), "make-task arguments")
    check_dual_path(path, fiber, placeholder.workspace_min_m, placeholder.workspace_max_m, args.span)
    truth, gap = drive_dual(fiber, path, start, args.settle)
    target = np.round(truth.keypoints_m, 5)
    validate(TaskConfig, body(target), str(out))
    write_task(out, body(target), f"# {args.name}: {args.description}\n# Target made by driving both grippers of the two-arm cell "
               "along recorded_path (see made_by); do not edit target_m by hand.\n")
    return {"task_file": str(out), "cell": "dual", "target_span_m": float(np.ptp(target, axis=0).max()),
            "target_height_range_m": float(np.ptp(target[:, 2])), "max_joint_gap_mm": gap * 1e3,
            "self_clearance_mm": float(truth.extra.get("self_clearance_m", float("nan"))) * 1e3}
