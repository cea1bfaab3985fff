"""UR5 kinematics against independent truth: hand-computed poses from the DH table and finite differences of FK."""

import math

import numpy as np
import pytest

from coiler.core.config import config_root, load
from coiler.core.geometry import rotation_error
from coiler.core.schemas import RobotConfig
from coiler.core.ur5 import UR5Kinematics


@pytest.fixture(scope="module")
def robot() -> RobotConfig:
    return load(RobotConfig, config_root() / "robot.yaml")


def test_zero_configuration_matches_the_dh_table(robot):
    # At q = 0 the UR5 arm is stretched along the DH base -x axis: flange at (a2 + a3, -(d4 + d6), d1 - d5), with its
    # axes x = base x, y = base z, z = base -y; the TCP offset is taken along those axes, then the base is moved.
    for base, tcp in (((0.45, -0.40, 0.0), (0.0, 0.0, 0.10)), ((0.1, 0.85, 0.02), (-0.06, 0.01, 0.10))):
        mounted = robot.model_copy(update={"base_position_m": base, "base_yaw_rad": 0.0, "tcp_offset_m": tcp})
        T = UR5Kinematics(mounted).tcp_pose(np.zeros(6))
        flange = np.array([-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465])
        expected = np.array(base) + flange + tcp[0] * np.array([1, 0, 0]) + tcp[1] * np.array([0, 0, 1]) + tcp[2] * np.array([0, -1, 0])
        np.testing.assert_allclose(T[:3, 3], expected, atol=1e-12)
        np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_home_points_the_tool_down(robot):
    T = UR5Kinematics(robot).tcp_pose(np.array(robot.home_rad))
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-4)


def test_base_yaw_rotates_the_whole_arm_about_the_base(robot):
    q = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.2])
    yaw = 0.7
    robot = robot.model_copy(update={"base_yaw_rad": 0.0})
    turned = robot.model_copy(update={"base_yaw_rad": yaw})
    T0 = UR5Kinematics(robot).tcp_pose(q)
    T1 = UR5Kinematics(turned).tcp_pose(q)
    Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    b = np.array(robot.base_position_m)
    np.testing.assert_allclose(T1[:3, 3], b + Rz @ (T0[:3, 3] - b), atol=1e-12)
    np.testing.assert_allclose(T1[:3, :3], Rz @ T0[:3, :3], atol=1e-12)


def test_fast_chain_equals_reference_chain(robot):
    kin = UR5Kinematics(robot)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        T, _ = kin.tcp_pose_and_jacobian(q)
        np.testing.assert_allclose(T, kin.frames(q)[-1], atol=1e-12)
        np.testing.assert_array_equal(np.array(kin.tcp_rows(q)), T[:3])  # one float chain, with or without Jacobian
        np.testing.assert_array_equal(kin.tcp_rows(list(q)), kin.tcp_rows(q))


def test_rig_and_controllers_share_one_kinematics(robot):
    """The URDF generator and the simulated arm use the one DH table and chain of `coiler.core.ur5`."""
    from coiler.core import ur5
    from sim_rig import make_urdf
    from sim_rig.ur5 import UR5

    assert make_urdf.UR5_DH is ur5.UR5_DH
    arm = UR5(robot)
    try:
        q = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.2])
        np.testing.assert_array_equal(arm.tcp_transform(q), UR5Kinematics(robot).tcp_pose_and_jacobian(q)[0])
        np.testing.assert_array_equal(arm.jacobian(q), UR5Kinematics(robot).jacobian(q))
    finally:
        arm.close()


def test_jacobian_matches_finite_differences_of_fk(robot):
    kin = UR5Kinematics(robot)
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(30):
        q = rng.uniform(-math.pi, math.pi, 6)
        J = kin.jacobian(q)
        T = kin.tcp_pose(q)
        J_fd = np.empty((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Tp, Tm = kin.tcp_pose(q + dq), kin.tcp_pose(q - dq)
            J_fd[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            J_fd[3:, i] = (rotation_error(T[:3, :3], Tp[:3, :3]) - rotation_error(T[:3, :3], Tm[:3, :3])) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-7)


def test_rotation_error_recovers_a_known_rotation():
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    for angle in (1e-4, 0.5, 2.5, math.pi - 1e-3, math.pi - 1e-7):
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
        np.testing.assert_allclose(rotation_error(np.eye(3), R), angle * axis, atol=1e-6)
