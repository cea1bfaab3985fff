"""UR5 model: the URDF's forward kinematics (PyBullet link frames) against an independent DH implementation, IK, Jacobian."""

import math

import numpy as np
import pybullet as p
import pytest

from coiler.core.config import config_root, load
from coiler.core.schemas import RobotConfig
from sim_rig import make_urdf
from sim_rig.ur5 import UR5, tool_down_quaternion

# Universal Robots' published UR5 DH parameters, typed in independently of sim_rig: (d, a, alpha) per joint.
DH = [(0.089159, 0.0, math.pi / 2), (0.0, -0.425, 0.0), (0.0, -0.39225, 0.0),
      (0.10915, 0.0, math.pi / 2), (0.09465, 0.0, -math.pi / 2), (0.0823, 0.0, 0.0)]


def dh_flange(q, base_xyz, base_yaw):
    """Flange pose (4x4) in the table frame by the textbook standard-DH product A_i = Rz(q) Tz(d) Tx(a) Rx(alpha)."""
    t = np.array([[math.cos(base_yaw), -math.sin(base_yaw), 0, base_xyz[0]],
                  [math.sin(base_yaw), math.cos(base_yaw), 0, base_xyz[1]], [0, 0, 1, base_xyz[2]], [0, 0, 0, 1.0]])
    for (d, a, al), th in zip(DH, q):
        a_i = np.array([[math.cos(th), -math.sin(th) * math.cos(al), math.sin(th) * math.sin(al), a * math.cos(th)],
                        [math.sin(th), math.cos(th) * math.cos(al), -math.cos(th) * math.sin(al), a * math.sin(th)],
                        [0, math.sin(al), math.cos(al), d], [0, 0, 0, 1.0]])
        t = t @ a_i
    return t


@pytest.fixture(scope="module")
def robot():
    return load(RobotConfig, config_root() / "robot.yaml")


@pytest.fixture(scope="module")
def arm(robot):
    a = UR5(robot)
    yield a
    a.close()


def test_shipped_urdf_is_what_the_generator_writes():
    assert make_urdf.ASSET.read_text() == make_urdf.urdf_text(), "run: python -m sim_rig.make_urdf"


def test_gripper_drawing_matches_configured_tcp(robot):
    assert np.allclose(robot.tcp_offset_m, (-make_urdf.GRIPPER_REACH_M, 0.0, make_urdf.GRIPPER_TCP_DEPTH_M))


def test_urdf_forward_kinematics_matches_dh_to_0p1_mm(arm, robot):
    rng = np.random.default_rng(0)
    worst_pos, worst_rot = 0.0, 0.0
    for _ in range(300):
        q = rng.uniform(arm.lower_rad, arm.upper_rad)
        ref = dh_flange(q, robot.base_position_m, robot.base_yaw_rad)
        got = arm.flange_pose_urdf(q)
        r_got = np.array(p.getMatrixFromQuaternion(got.quaternion_xyzw.tolist())).reshape(3, 3)
        worst_pos = max(worst_pos, float(np.linalg.norm(got.position_m - ref[:3, 3])))
        worst_rot = max(worst_rot, float(np.abs(r_got - ref[:3, :3]).max()))
        # the fast DH model used every physics step agrees too (TCP)
        tcp_ref = ref[:3, 3] + ref[:3, :3] @ np.array(robot.tcp_offset_m)
        assert np.linalg.norm(arm.tcp_transform(q)[:3, 3] - tcp_ref) < 1e-9
    assert worst_pos < 1e-4, f"URDF flange position differs from DH by {worst_pos * 1e3:.4f} mm"
    assert worst_rot < 1e-6


def test_urdf_limits_and_masses(arm):
    c, b = arm.kin_client, arm.body_id
    infos = [p.getJointInfo(b, j, physicsClientId=c) for j in range(6)]
    assert [i[1].decode() for i in infos] == list(make_urdf.JOINT_NAMES)
    assert [i[8] for i in infos] == pytest.approx([-2 * math.pi] * 2 + [-math.pi] + [-2 * math.pi] * 3)
    masses = [p.getDynamicsInfo(b, j, physicsClientId=c)[0] for j in range(6)]  # the fixed base reports 0
    assert masses == pytest.approx([3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    assert '<mass value="4"/>' in make_urdf.urdf_text().split('<link name="link_1">')[0]


def test_jacobian_matches_finite_differences(arm):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(-3, 3, 6)
        jac = arm.jacobian(q)
        eps = 1e-6
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            t1, t0 = arm.tcp_transform(q + dq), arm.tcp_transform(q - dq)
            assert np.allclose((t1[:3, 3] - t0[:3, 3]) / (2 * eps), jac[:3, i], atol=1e-6)
            dr = t1[:3, :3] @ t0[:3, :3].T  # ≈ I + [w]x · 2 eps
            w = np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]]) / 2 / (2 * eps)
            assert np.allclose(w, jac[3:, i], atol=1e-6)


def test_ik_reaches_tool_down_targets_at_table_height(arm):
    rng = np.random.default_rng(2)
    for _ in range(25):
        r, ang = rng.uniform(0.3, 0.6), rng.uniform(0.2, math.pi - 0.2)
        target = np.array([r * math.cos(ang), r * math.sin(ang), 0.0005])
        quat = tool_down_quaternion(rng.uniform(-math.pi, math.pi))
        q, pos_err, rot_err = arm.solve_ik(target, quat)
        if pos_err > 1e-5:  # outside the reach of this base pose: must then be clearly out, not a stalled solve
            assert np.linalg.norm(target[:2] - np.asarray(arm.config.base_position_m[:2])) > 0.8
            continue
        assert rot_err < 1e-5 and arm.within_limits(q)
        tcp = arm.tcp_pose(q)
        assert np.linalg.norm(tcp.position_m - target) < 1e-5


def test_workspace_of_the_0p6_fiber_is_mostly_reachable_and_well_conditioned(arm):
    """The base pose claim of configs/robot.yaml: tool-down at table height over the 0.6 m fiber's half-disk."""
    ok = total = 0
    for x in np.arange(-0.6, 0.61, 0.1):
        for y in np.arange(0.0, 0.61, 0.1):
            if not 0.25 <= math.hypot(x, y) <= 0.6:
                continue
            total += 1
            q, err, _ = arm.solve_ik(np.array([x, y, 0.0005]), tool_down_quaternion(0.0))
            ok += err < 1e-5 and np.linalg.svd(arm.jacobian(q), compute_uv=False).min() > 0.05
    assert ok >= 0.8 * total, f"only {ok}/{total} workspace points reachable and well conditioned"
