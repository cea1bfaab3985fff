"""The two-arm cell's physical trial set-up (its cell file's ``setup: hanging_two_arms``): the settings checks and the
parts — rig, the hanging start with its seeded jitter, two-view sensor, both arms' motion, the two-arm target.

Named after its cell because what it builds is physically specific to it (two arms holding a hanging fiber); the
shared wiring (controller, loop, run folder) is `coiler.trial.cell_setup` / `run_trial`, as for every cell. The seed fixes the
trial: the fiber parameters (drawn from the fiber's ranges when the task randomises them) and the start jitter of
`coiler.tasks.HangingArc` — after the rig's reset (both tools down, the fiber hanging between them), both grippers are
driven in lockstep (`coiler.dual_path.DualPathDriver`) to grip points moved by up to ``position_jitter_m`` per axis
and tools turned by up to ``orientation_jitter_rad`` about a random axis, then held for the rig's ``settle_s`` so the
fiber comes to rest before the first tick.
"""

from __future__ import annotations

import math

import numpy as np

from coiler.cell_setup import CellParts, drawn_values
from coiler.cells import CellConfig
from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError
from coiler.core.geometry import rotvec_matrix
from coiler.core.types import DualControlTarget
from coiler.dual_path import DualPathDriver
from coiler.dual_perception import make_dual_sensor
from coiler.loop import LoopConfig, pose_grippers
from coiler.settings_check import check_rates
from coiler.tasks import Task
from controllers.config import MotionConfig, load_mpc_config
from controllers.motion import LockstepMotion

#: seed stream of the start jitter (its own, so the fiber draws of a seed are those of the rig's reset)
JITTER_STREAM = 1


def start_jitter(seed: int, position_jitter_m: float, orientation_jitter_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The seed's start jitter: per arm a grip-point offset (2, 3) (uniform in ± ``position_jitter_m`` per axis) and a
    tool rotation vector (2, 3) (uniform random axis, angle uniform in [0, ``orientation_jitter_rad``])."""
    rng = np.random.default_rng([seed, JITTER_STREAM])
    offsets = rng.uniform(-1.0, 1.0, (2, 3)) * position_jitter_m
    axes = rng.normal(size=(2, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, 1.0, 2) * orientation_jitter_rad
    return offsets, axes * angles[:, None]


def check_dual_stretch(loop: LoopConfig, mpc, fiber_length_m: float) -> None:
    """The loop's overstretch stop lies beyond what the two-arm MPC's distance bound lets the grippers reach in a tick.

    The MPC bounds the gripper distance by ``overstretch_fraction · L`` through the half-plane along the current chord;
    in one tick both grippers can slide sideways at the linear bound, s = 2·|v_max|·dt, which puts them √(r² + s²) apart
    (the planar cell's `coiler.settings_check.check_stretch` with two moving ends). A one-line `ConfigError` if not.
    """
    lin = list(mpc.twist_max) * 3 if len(mpc.twist_max) == 1 else list(mpc.twist_max[:3])
    reach = math.hypot(mpc.overstretch_fraction * fiber_length_m, 2.0 * math.hypot(*lin) * mpc.dt_s)
    stop = loop.overstretch_stop_fraction * fiber_length_m
    if not reach < stop:
        raise ConfigError(
            f"{config_root() / 'controllers' / 'mpc_dual.yaml'}: field 'overstretch_fraction': expected a margin below the "
            f"loop's protective stop ({config_root() / 'loop.yaml'}: overstretch_stop_fraction {loop.overstretch_stop_fraction:g}): "
            f"one tick of both grippers' sideways motion at the MPC's limit {mpc.overstretch_fraction:g} L reaches "
            f"{reach / fiber_length_m:.4f} L on the {fiber_length_m:g} m fiber")


def hanging_checks(task: Task, opts, loop_cfg: LoopConfig, mpc_cfg, cell: CellConfig) -> None:
    """The two-arm cell's settings: no calibration file (its cameras are calibrated in the rig), the loop's rates, its
    gripper-to-gripper stretch stop against the two-arm MPC's bound."""
    from sim_rig.dual_config import load_dual_robot_config

    if opts.calibration_path is not None:
        raise ConfigError("--calibration: not used on the dual cell (its cameras are calibrated from board images rendered in the rig)")
    check_rates(loop_cfg, mpc_cfg, load_dual_robot_config(cell.path("robots")).arms[0].servo_hz, config_root())
    check_dual_stretch(loop_cfg, load_mpc_config("mpc_dual", config_root(), opts.realtime), task.fiber.length_m)


def hanging_parts(task: Task, opts, loop_cfg: LoopConfig, cell: CellConfig) -> CellParts:
    """The two-arm cell: the rig with the task's hanging start and the seed's start jitter driven in, the calibrated
    two-view sensor, both arms' motion and kinematics, the two-arm target."""
    from sim_rig.dual import DualArmRig
    from sim_rig.dual_config import load_dual_rig_config, load_dual_robot_config

    cfg, init = task.config, task.config.initial
    robots = load_dual_robot_config(cell.path("robots"))
    base = load_dual_rig_config(cell.path("rig"))
    rig_cfg = base.model_copy(update={"randomize": cfg.randomize_fiber, "span_m": init.span_m,
                                      "hold_height_m": init.hold_height_m, "span_center_m": tuple(init.span_center_m)})
    rig = DualArmRig.from_names(fiber=task.fiber, rig_config=rig_cfg, camera_config=cell.path("cameras"), robot_config=robots)
    try:
        sensor = make_dual_sensor(rig, perception=cell.path("perception"))  # may reset the rig once to render the calibration boards: reset after it
        rig.reset(opts.seed)
        motion = LockstepMotion(robots.arms, load(MotionConfig, config_root() / "controllers" / "motion.yaml"))
        motion.reset(rig.joint_states())
        offsets, rotvecs = start_jitter(opts.seed, init.position_jitter_m, init.orientation_jitter_rad)
        if np.any(offsets) or np.any(rotvecs):
            driver = DualPathDriver(rig, motion, motion.kinematics, robots.arms[0].servo_hz, loop_cfg.tick_hz, task.fiber.length_m)
            poses = driver.poses()
            driver.go_to([(T[:3, 3] + o, rotvec_matrix(r) @ T[:3, :3]) for T, o, r in zip(poses, offsets, rotvecs)],
                         where=f"task {task.name}: start jitter of seed {opts.seed}")
            driver.hold(rig_cfg.settle_s, where=f"task {task.name}: settling after the start jitter")
        start = motion.tcp_poses(rig.joint_states())
        target = DualControlTarget(
            cfg.target, cfg.weights, task.fiber.length_m, start_grippers=start,
            base_positions_m=np.array([a.base_position_m for a in robots.arms], float),
            workspace_min_m=np.tile(np.asarray(cfg.workspace_min_m, float), (2, 1)),
            workspace_max_m=np.tile(np.asarray(cfg.workspace_max_m, float), (2, 1)),
        )
    except BaseException:
        rig.close()
        raise
    drawn = drawn_values(task, rig.params, None)
    drawn.update({"grip_offsets_m": offsets.tolist(), "tool_rotations_rad": rotvecs.tolist(),
                  "tool_rotation_angles_rad": [float(np.linalg.norm(r)) for r in rotvecs]})
    extra = {"initial_grippers_m": [np.asarray(p.position_m, float).tolist() for p in start],
             "initial_gripper_distance_m": float(math.dist(start[0].position_m, start[1].position_m))}
    overhead = sensor.cams[0]  # the cameras' first view (overhead): the video's image and projection
    return CellParts(rig, sensor, motion, pose_grippers(motion.tcp_poses), target, robots.arms[0].servo_hz, overhead.project,
                     drawn, extra)
