"""LockstepMotion with two arms: both TCPs follow 6-DOF twists (checked on the kinematics: straight line and rotation about a fixed
axis), the joint limits hold for both command streams, and a bad control decelerates both arms."""

import numpy as np
import pytest
from test_motion import _check_limits

from coiler.core.errors import CoilerError
from coiler.core.geometry import matrix_quat, rotation_log
from coiler.core.types import JointState, MotionStatus
from coiler.core.ur5 import UR5Kinematics
from controllers.config import MotionConfig
from controllers.layout import ANGULAR, LINEAR, ControlLayout
from controllers.motion import LockstepMotion, worst_status
from sim_rig.dual_config import load_dual_robot_config
from sim_rig.ur5 import dls_ik


def DualTwistMotion(arms, config=None):
    """The motion generator with the two-arm layout (both arms' full twists)."""
    return LockstepMotion(arms, config, ControlLayout.uniform(LINEAR + ANGULAR, 2))


@pytest.fixture(scope="module")
def arms():
    return load_dual_robot_config().arms


def _states(arms):
    return [JointState(np.asarray(a.home_rad, float), np.zeros(6), 0.0) for a in arms]


def _run(motion, u, n):
    return [motion.step(u) for _ in range(n)]


def test_both_tcps_follow_a_six_dof_twist_in_position_and_orientation(arms):
    motion = DualTwistMotion(arms)
    motion.reset(_states(arms))
    u = np.array([0.03, -0.02, 0.015, 0.10, -0.06, 0.15,  # arm 0
                  -0.02, 0.025, -0.01, -0.08, 0.05, -0.2])  # arm 1
    _run(motion, u, 250)  # 0.5 s: the shaping has settled on the constant twist
    assert motion.status is MotionStatus.OK
    q0 = motion.commanded_positions()
    T0 = [k.tcp_pose(q) for k, q in zip(motion.kinematics, q0)]
    n = 500
    _run(motion, u, n)
    assert motion.status is MotionStatus.OK
    q1 = motion.commanded_positions()
    T = n * motion.dt_s
    for a, (k, q, Ta) in enumerate(zip(motion.kinematics, q1, T0)):
        Tb = k.tcp_pose(q)
        v, w = u[6 * a : 6 * a + 3], u[6 * a + 3 : 6 * a + 6]
        # constant TCP-point velocity: a straight line; constant table-frame angular velocity: R(t) = exp([w] t) R0
        np.testing.assert_allclose(Tb[:3, 3] - Ta[:3, 3], v * T, atol=2e-5)
        np.testing.assert_allclose(rotation_log(Tb[:3, :3] @ Ta[:3, :3].T), w * T, atol=2e-4)
        # and the commanded joint velocity makes that twist (DLS takes the Jacobian half a cycle back: 1e-4)
        np.testing.assert_allclose(k.jacobian(q) @ motion.commanded_velocities()[a], u[6 * a : 6 * a + 6], atol=1e-4)


def test_random_controls_keep_both_arms_within_their_limits(arms):
    rng = np.random.default_rng(4)
    motion = DualTwistMotion(arms)
    motion.reset(_states(arms))
    q0 = motion.commanded_positions()
    cmds = []
    for _ in range(30):
        u = rng.uniform(-1, 1, 12) * np.tile([0.25, 0.25, 0.25, 1.5, 1.5, 1.5], 2)  # well beyond what the joints can follow
        cmds += _run(motion, u, int(rng.integers(5, 60)))
    for a, m in enumerate(motion.arms):
        _check_limits(m, [c[a] for c in cmds], q0[a], f"arm {a}")


@pytest.mark.parametrize("bad", [np.full(12, np.nan), np.zeros(6), np.zeros(13), "fast", None,
                                 np.r_[np.zeros(11), np.inf]])
def test_a_bad_control_decelerates_both_arms_with_error_status(arms, bad):
    motion = DualTwistMotion(arms)
    motion.reset(_states(arms))
    u = np.array([0.04, 0.0, 0.0, 0.0, 0.0, 0.2, -0.04, 0.0, 0.0, 0.0, 0.0, -0.2])
    _run(motion, u, 300)
    speed0 = np.abs(motion.commanded_velocities()).max(axis=1)
    assert np.all(speed0 > 0.01)
    q0, v0 = motion.commanded_positions(), motion.commanded_velocities()
    cmds = _run(motion, bad, 400)
    assert motion.status is MotionStatus.ERROR and motion.statuses == (MotionStatus.ERROR, MotionStatus.ERROR)
    for a, m in enumerate(motion.arms):
        speeds = [np.abs(c[a].velocities_rad_s).max() for c in cmds]
        assert speeds[-1] < 1e-9 and max(speeds) <= speed0[a] + 1e-9
        _check_limits(m, [c[a] for c in cmds], q0[a], f"arm {a} braking", v0=v0[a])
    motion.step(u)
    assert motion.status is MotionStatus.OK  # a good control is followed again


def test_stop_brakes_both_arms_until_resume(arms):
    motion = DualTwistMotion(arms)
    motion.reset(_states(arms))
    u = np.r_[0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.03, 0.0, 0.0, 0.0, 0.0]
    _run(motion, u, 200)
    motion.stop()
    assert motion.stopped
    _run(motion, u, 300)
    assert motion.status is MotionStatus.STOPPED and np.abs(motion.commanded_velocities()).max() < 1e-9
    motion.resume()
    motion.step(u)
    assert motion.status is MotionStatus.OK


def test_reset_names_the_arm_of_a_bad_state_and_needs_two_states(arms):
    motion = DualTwistMotion(arms)
    states = _states(arms)
    with pytest.raises(CoilerError, match="expected 2 joint states"):
        motion.reset(states[:1])
    states[1] = JointState(np.full(6, np.nan), np.zeros(6), 0.0)
    with pytest.raises(CoilerError, match="^arm 1: "):
        motion.reset(states)
    with pytest.raises(CoilerError, match="expected 2 arms"):
        DualTwistMotion(arms[:1])


def test_tcp_poses_match_the_kinematics(arms):
    motion = DualTwistMotion(arms)
    states = _states(arms)
    rng = np.random.default_rng(1)
    states = [JointState(s.positions_rad + rng.normal(0, 0.3, 6), np.zeros(6), 0.0) for s in states]
    for k, s, pose in zip(motion.kinematics, states, motion.tcp_poses(states)):
        T = k.tcp_pose(s.positions_rad)
        np.testing.assert_allclose(pose.position_m, T[:3, 3])
        x, y, z, w = pose.quaternion_xyzw
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)


def test_quaternion_of_half_turns_and_worst_status():
    for R in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]), np.eye(3)):
        q = matrix_quat(R)
        assert np.isclose(np.linalg.norm(q), 1.0) and q[3] >= 0
    assert worst_status([MotionStatus.OK, MotionStatus.LIMITED]) is MotionStatus.LIMITED
    assert worst_status([MotionStatus.ERROR, MotionStatus.STOPPED]) is MotionStatus.ERROR


def test_an_internal_error_of_one_arm_stops_both(arms, monkeypatch):
    motion = DualTwistMotion(arms)
    motion.reset(_states(arms))
    u = np.r_[0.03, 0.0, 0.0, 0.0, 0.0, 0.0, -0.03, 0.0, 0.0, 0.0, 0.0, 0.0]
    _run(motion, u, 200)
    arm1 = motion.arms[1]
    real_step = arm1.step

    def failing_step(twist):  # the generator's own failure on a valid twist (e.g. a Ruckig error)
        cmd = real_step(twist)
        arm1.status = MotionStatus.ERROR
        return cmd

    monkeypatch.setattr(arm1, "step", failing_step)
    motion.step(u)
    assert motion.status is MotionStatus.ERROR and motion.stopped
    monkeypatch.setattr(arm1, "step", real_step)
    _run(motion, u, 300)
    assert motion.statuses == (MotionStatus.STOPPED, MotionStatus.STOPPED)
    assert np.abs(motion.commanded_velocities()).max() < 1e-9


def test_no_command_of_either_arm_goes_below_the_table_top(arms):
    """Each arm's generator holds the table-top hard limit: both TCPs start 0.2 mm above the table, seeded random
    12-D controls (downward-biased, tilting, huge, NaN) and stops; every command of both arms has its TCP (forward
    kinematics of the commanded joints) at or above `tcp_limit_m`."""
    cfg = MotionConfig()
    kins = [UR5Kinematics(a) for a in arms]
    starts = []
    for a, k in zip(arms, kins):
        T = k.tcp_pose(np.asarray(a.home_rad, float))
        p = T[:3, 3].copy()
        p[2] = 2e-4
        q = dls_ik(k, np.asarray(a.home_rad, float), p, T[:3, :3], np.array(a.limits.position_min_rad),
                   np.array(a.limits.position_max_rad), tolerance_m=1e-9)
        assert abs(k.tcp_pose(q)[2, 3] - 2e-4) < 1e-6
        starts.append(JointState(q, np.zeros(6), 0.0))
    motion = DualTwistMotion(arms, cfg)
    motion.reset(starts)
    rng = np.random.default_rng(26)
    lowest = [np.inf, np.inf]
    for _ in range(60):
        kind = rng.choice(["down", "huge", "nan", "stop"], p=[0.7, 0.1, 0.1, 0.1])
        u = np.concatenate([np.r_[rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.3, 0.02), rng.uniform(-1.0, 1.0, 3)] for _ in arms])
        if kind == "huge":
            u = u * 1e3
        elif kind == "nan":
            u[rng.integers(12)] = np.nan
        elif kind == "stop":
            motion.stop()
        for _ in range(int(rng.integers(5, 60))):
            for i, cmd in enumerate(motion.step(u)):
                z = float(kins[i].tcp_pose(cmd.positions_rad)[2, 3])
                assert z >= cfg.tcp_limit_m, f"arm {i}: TCP at {z * 1e3:.4f} mm after a {kind} control"
                lowest[i] = min(lowest[i], z)
        motion.resume()
    assert max(lowest) < cfg.tcp_limit_m + 1e-4  # both arms were driven onto the limit
    assert motion.floor_overrides > 0


def test_a_floor_override_ranks_between_limited_and_a_stop():
    assert worst_status([MotionStatus.LIMITED, MotionStatus.FLOOR, MotionStatus.OK]) is MotionStatus.FLOOR
    assert worst_status([MotionStatus.FLOOR, MotionStatus.STOPPED]) is MotionStatus.STOPPED
