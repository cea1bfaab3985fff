"""Each implementation satisfies the interface the loop sees it through (coiler/core/interfaces.py)."""

import numpy as np

from coiler.core.config import config_root, load, load_named
from coiler.core.interfaces import Controller, GroundTruth, KeypointSensor, MotionGenerator, Predictor, Rig
from coiler.core.schemas import FiberConfig


def test_sim_rig_is_a_rig_with_ground_truth():
    from sim_rig.rig import SimRig

    rig = SimRig.from_names("fiber_0p6")
    try:
        assert isinstance(rig, Rig) and isinstance(rig, GroundTruth)
    finally:
        rig.close()


def test_marker_sensor_is_a_keypoint_sensor():
    from perception.sensor import MarkerSensor

    assert issubclass(MarkerSensor, KeypointSensor)


def test_twist_motion_is_a_motion_generator_with_a_typed_status():
    from coiler.core.types import JointState, MotionStatus
    from controllers.motion import TwistMotion
    from sim_rig.rig import load_robot_config

    robot = load_robot_config(None)
    motion = TwistMotion(robot)
    assert isinstance(motion, MotionGenerator)
    motion.reset(JointState(np.asarray(robot.home_rad, float), np.zeros(6), 0.0))
    for twist in (np.array([0.02, 0.0, 0.1]), np.array([np.nan, 0.0, 0.0])):
        motion.step(twist)
        assert isinstance(motion.status, MotionStatus)
    assert motion.status is MotionStatus.ERROR


def test_shape_controller_and_predictors():
    from coiler.predictor import default_model_path, load_predictor
    from controllers.config import MPCConfig
    from controllers.planar_physical import GripperYawSource, PlanarPhysicalConfig
    from controllers.shape_controller import MpcShapeController

    fiber = load_named(FiberConfig, "fibers", "fiber_0p6")
    rod = load(PlanarPhysicalConfig, config_root() / "controllers" / "rod_physical.yaml").build(fiber, 0.1)
    rod.set_gripper_yaw(1.5)  # the arc's end tangent
    for pred in (load_predictor(default_model_path("fiber_0p6")), rod):
        assert isinstance(pred, Predictor)
        s = np.linspace(0, 0.6, 13)
        arc = np.c_[np.sin(2.5 * s) / 2.5, (1 - np.cos(2.5 * s)) / 2.5]
        f0, J = pred.jacobian(np.repeat(arc[None], pred.m + 1, axis=0), np.zeros(3))
        assert np.shape(f0) == (13, 2) and np.shape(J) == (26, 3) and np.all(np.isfinite(J))
    ctrl = MpcShapeController(GripperYawSource(rod), load(MPCConfig, config_root() / "controllers" / "mpc.yaml"), 13, 2, 3)
    assert isinstance(ctrl, Controller)
