"""examples/custom_controller.py: a controller written outside coiler, on the shipped .pt alone, runs in coiler's loop
(seeded case1 trial, the same rig, sensor and motion as `coiler run`) and reduces the shape error."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from coiler.core.interfaces import Controller

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "coiler" / "models" / "pignn_fiber_0p6.pt"


def _example():
    spec = importlib.util.spec_from_file_location("custom_controller", ROOT / "examples" / "custom_controller.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_case(controller, task_name: str, seed: int, duration_s: float, runs_root: Path):
    """The wiring of `coiler.trial.run_trial`, minus the run folder, for any `Controller` with a `history_len`."""
    from coiler.core.config import config_root, load
    from coiler.core.types import ControlTarget
    from coiler.clock import LockstepClock
    from coiler.loop import CoilingLoop, LoopConfig
    from coiler.rig_calibration import ensure_calibration
    from coiler.tasks import load_task
    from controllers.config import MotionConfig
    from controllers.kinematics import UR5Kinematics
    from controllers.motion import TwistMotion
    from perception.sensor import MarkerSensor
    from sim_rig.rig import SimRig, load_rig_config

    task = load_task(task_name)
    cfg = task.config
    rng = np.random.default_rng(seed)
    curvature = cfg.initial.curvature_1_m + rng.uniform(-1.0, 1.0) * cfg.initial.curvature_jitter_1_m
    base = load_rig_config(None)
    rig_cfg = base.model_copy(update={"randomize": cfg.randomize_fiber, "initial_layout": base.initial_layout.model_copy(
        update={"curvature_1_m": float(curvature)})})
    rig = SimRig.from_names(fiber=task.fiber, rig_config=rig_cfg)
    try:
        calib = ensure_calibration(rig, runs_root)
        rig.reset(seed)
        clip = np.asarray(rig_cfg.clip_position_m, float)
        sensor = MarkerSensor.from_files(calib, task.fiber, clip, camera=rig.camera_config, clip_heading_rad=rig_cfg.clip_yaw_rad)
        motion = TwistMotion(rig.robot_config, load(MotionConfig, config_root() / "controllers" / "motion.yaml"))
        kin = UR5Kinematics(rig.robot_config)

        def gripper_pose(q):
            T = kin.tcp_pose(q)
            return T[:3, 3].copy(), math.atan2(T[1, 0], T[0, 0])

        target = ControlTarget(cfg.target, cfg.weights, clip, task.fiber.length_m, np.asarray(cfg.workspace_min_m, float),
                               np.asarray(cfg.workspace_max_m, float), keepout_center_m=np.asarray(rig.robot_config.base_position_m[:2], float))
        loop_cfg = load(LoopConfig, config_root() / "loop.yaml")
        loop = CoilingLoop(rig, sensor, controller, motion, gripper_pose, target, history_len=controller.history_len,
                           servo_hz=rig.robot_config.servo_hz, config=loop_cfg, truth=rig, clock=LockstepClock(1.0 / loop_cfg.tick_hz))
        return loop.run(duration_s)
    finally:
        rig.close()


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    controller = _example().JacobianStepController(MODEL)
    return controller, run_case(controller, "case1", seed=0, duration_s=10.0, runs_root=tmp_path_factory.mktemp("runs"))


def test_example_satisfies_the_controller_protocol(trial):
    controller, _ = trial
    assert isinstance(controller, Controller)
    assert controller.history_len == 3  # m + 1 from the model's metadata


def test_example_controller_reduces_the_shape_error(trial):
    _, result = trial
    assert not result.faulted, result.fault_reason
    assert {r.controller_status for r in result.ticks} == {"ok"}
    errors = np.array([r.shape_error_m for r in result.ticks])
    print(f"shape error {errors[0] * 100:.2f} cm -> {errors[-1] * 100:.2f} cm, min {errors.min() * 100:.2f} cm")
    # measured: 9.05 -> 0.38 cm (seeds 1, 2: 9.39 -> 0.41, 10.07 -> 0.49 cm); the task's tolerance is 1 cm
    assert errors[0] > 0.05
    assert errors[-1] < 0.01 and errors[-1] < 0.1 * errors[0]
