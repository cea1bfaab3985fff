"""The two-arm shape controller on a known linear plant X' = J u (J (39, 12) of rank 12): with its constraints inactive
it drives the 39-D keypoint error to the least-squares optimum (the target's projection onto x0 + range J), with a
given Jacobian and with the online-learning source that probes the 12 directions first; model faults are safe."""

import numpy as np
import pytest
from test_dual_mpc import BASES, GRIP, TWO_ARMS, WIDE, DualMPCConfig, hanging

from coiler.core.interfaces import Controller
from coiler.core.types import DualControlTarget, JointState, Keypoints, MotionStatus, Observation, Pose, SensorStatus
from controllers.jacobian_sources import ConstantJacobianSource, OnlineJacobianSource
from controllers.shape_controller import MpcShapeController, tool_axis

N, NU, DT = 13, 12, 0.1


def DualShapeController(source, config, n_keypoints):
    """The shape controller with the two-arm layout."""
    return MpcShapeController(source, config, n_keypoints, 3, NU, TWO_ARMS)


DOWN_Q = np.array([1.0, 0.0, 0.0, 0.0])  # 180° about x: tool axis −z


def _config():
    return DualMPCConfig(**{**WIDE, "twist_max": [0.08, 0.08, 0.08, 0.6, 0.6, 0.6], "accel_max": [0.4, 0.4, 0.4, 3.0, 3.0, 3.0],
                            "osqp": WIDE["osqp"].model_copy(update={"eps_abs": 1e-8, "eps_rel": 1e-8})})


def _plant(seed):
    rng = np.random.default_rng(seed)
    J = rng.normal(0, 0.5, (3 * N, NU))
    assert np.linalg.matrix_rank(J) == NU
    return J


def _target(Xs):
    starts = tuple(Pose(GRIP[a].copy(), DOWN_Q) for a in range(2))
    return DualControlTarget(Xs, np.ones(N), 100.0, starts, BASES.copy())


def _obs(X, X_prev, u_prev, grip):
    poses = tuple(Pose(grip[a].copy(), DOWN_Q) for a in range(2))
    return Observation.from_poses(Keypoints(X, np.ones(N), SensorStatus.OK, 0.0), np.stack([X_prev, X]), poses, u_prev, 0.0)


def _run(ctrl, J, X0, ticks):
    X, X_prev, u, grip = X0.copy(), X0.copy(), np.zeros(NU), GRIP.copy()
    statuses = []
    for _ in range(ticks):
        dec = ctrl.step(_obs(X, X_prev, u, grip))
        statuses.append(dec.status)
        assert dec.twist.shape == (NU,)
        assert np.all(np.abs(dec.twist) <= ctrl.mpc.u_max + 1e-9)
        u = dec.twist
        X_prev, X = X, X + DT * (J @ u).reshape(N, 3)
        grip = grip + DT * u.reshape(2, 6)[:, :3]
    return X, statuses


def _least_squares_optimum(J, X0, Xs):
    e = (Xs - X0).ravel()
    return X0.ravel() + J @ np.linalg.lstsq(J, e, rcond=None)[0]


@pytest.mark.parametrize("seed", [0, 1])
def test_drives_the_keypoint_error_to_the_least_squares_optimum(seed):
    J = _plant(seed)
    rng = np.random.default_rng(10 + seed)
    X0 = hanging()
    Xs = X0 + rng.normal(0, 0.03, X0.shape)  # generally not reachable: 39 coordinates, 12 inputs
    ctrl = DualShapeController(ConstantJacobianSource(J), _config(), N)
    assert isinstance(ctrl, Controller)
    ctrl.reset(_target(Xs))
    X, statuses = _run(ctrl, J, X0, 200)
    assert set(statuses) == {"ok"}
    X_opt = _least_squares_optimum(J, X0, Xs)
    residual = np.linalg.norm(Xs.ravel() - X_opt)
    assert residual > 0.05  # the optimum leaves an error: the test is about reaching the best one, not zero
    np.testing.assert_allclose(X.ravel(), X_opt, atol=1e-4)
    assert np.linalg.norm(Xs.ravel() - X.ravel()) == pytest.approx(residual, abs=1e-5)


def test_online_learning_probes_all_12_directions_then_reaches_the_optimum():
    J = _plant(2)
    X0 = hanging()
    Xs = X0 + np.random.default_rng(3).normal(0, 0.03, X0.shape)
    probe = np.tile([0.02, 0.02, 0.02, 0.2, 0.2, 0.2], 2)
    source = OnlineJacobianSource(3 * N, NU, DT, probe_twist=probe, probe_ticks=1, gain=0.3)
    ctrl = DualShapeController(source, _config(), N)
    ctrl.reset(_target(Xs))
    X, statuses = _run(ctrl, J, X0, 260)
    assert statuses[:2 * NU] == ["probing"] * (2 * NU) and statuses[2 * NU] == "ok"
    np.testing.assert_allclose(source.est.J, J, atol=1e-8)  # the probes identify the linear plant exactly
    np.testing.assert_allclose(X.ravel(), _least_squares_optimum(J, X0, Xs), atol=1e-4)


class _Broken:
    history_len = 2

    def __init__(self, mode):
        self.mode = mode

    def reset(self):
        pass

    def probe(self, obs):
        return None

    def linearize(self, obs, u_ref):
        if self.mode == "raise":
            raise RuntimeError("boom")
        return np.full(3 * N, np.nan), np.zeros((3 * N, NU)), {}


@pytest.mark.parametrize("mode,status", [("raise", "model_error: RuntimeError"), ("nan", "model_nan")])
def test_model_faults_and_bad_poses_give_the_safe_decelerating_twist(mode, status):
    ctrl = DualShapeController(_Broken(mode), _config(), N)
    X0 = hanging()
    ctrl.reset(_target(X0))
    u = np.full(NU, 0.05)
    dec = ctrl.step(_obs(X0, X0, u, GRIP))
    assert dec.status == status
    np.testing.assert_allclose(dec.twist, np.maximum(u - ctrl.mpc.du_max, 0.0))
    good = DualShapeController(ConstantJacobianSource(_plant(0)), _config(), N)
    good.reset(_target(X0))
    bad = Observation.from_poses(Keypoints(X0, np.ones(N), SensorStatus.OK, 0.0), np.stack([X0, X0]), (), u, 0.0)
    assert good.step(bad).status == "mpc_invalid_input"


def test_wrong_targets_are_errors_and_the_tool_axis_of_a_pose():
    ctrl = DualShapeController(ConstantJacobianSource(_plant(0)), _config(), N)
    with pytest.raises(ValueError, match="expected"):
        ctrl.reset(_target(np.zeros((N, 2))))
    with pytest.raises(ValueError, match="two-arm target"):
        ctrl.reset(DualControlTarget(np.zeros((N, 3)), np.ones(N), 0.6, (), BASES))
    np.testing.assert_allclose(tool_axis(Pose(np.zeros(3), DOWN_Q)), [0.0, 0.0, -1.0])
    c, s = np.cos(0.3), np.sin(0.3)  # 0.6 rad about y: z → (sin 0.6, 0, cos 0.6)
    np.testing.assert_allclose(tool_axis(Pose(np.zeros(3), np.array([0.0, s, 0.0, c]))), [np.sin(0.6), 0.0, np.cos(0.6)], atol=1e-15)


def test_closed_loop_with_both_arms_and_kinematics_reaches_a_reachable_target():
    """DualShapeController → DualTwistMotion (500 Hz, both arms) → each UR5's forward kinematics → a string-like fiber
    (keypoints on a fixed sag below the TCP-to-TCP segment). Checks the whole two-arm chain and its frames without the
    simulator: the 12-D control planned in the table frame moves both real TCPs so the keypoints reach a target made by
    the same plant; the tools stay within their cone; the shipped two-arm MPC config (no wall cap)."""
    from controllers.config import load_mpc_config
    from controllers.motion import LockstepMotion
    from sim_rig.dual_config import load_dual_robot_config

    arms = load_dual_robot_config().arms
    motion = LockstepMotion(arms, layout=TWO_ARMS)
    states = [JointState(np.asarray(a.home_rad, float), np.zeros(6), 0.0) for a in arms]
    motion.reset(states)
    s = np.linspace(0, 1, N)
    sag = np.c_[np.zeros(N), np.zeros(N), -0.1 * 4 * s * (1 - s)]

    def layout(p):
        return (1 - s)[:, None] * p[0] + s[:, None] * p[1] + sag

    J = np.zeros((3 * N, NU))
    for i in range(N):
        J[3 * i : 3 * i + 3, 0:3] = (1 - s[i]) * np.eye(3)
        J[3 * i : 3 * i + 3, 6:9] = s[i] * np.eye(3)
    start = motion.tcp_poses(states)
    p_start = np.array([p.position_m for p in start])
    goal = np.array([[-0.20, 0.40, 0.30], [0.20, 0.22, 0.38]])
    cfg = load_mpc_config("mpc_dual", realtime=False)
    ctrl = DualShapeController(ConstantJacobianSource(J), cfg, N)
    ctrl.reset(DualControlTarget(layout(goal), np.ones(N), 0.6, start, BASES.copy()))
    u = np.zeros(NU)
    steps = round(arms[0].servo_hz * cfg.dt_s)
    X_prev = layout(p_start)
    errors, worst_tilt = [], 0.0
    for _ in range(80):
        q = motion.commanded_positions()
        poses = motion.tcp_poses([JointState(qa, np.zeros(6), 0.0) for qa in q])
        X = layout(np.array([p.position_m for p in poses]))
        errors.append(np.linalg.norm(X - layout(goal), axis=1).mean())
        dec = ctrl.step(Observation.from_poses(Keypoints(X, np.ones(N), SensorStatus.OK, 0.0), np.stack([X_prev, X]), poses, u, 0.0))
        assert dec.status == "ok", dec.status
        u, X_prev = dec.twist, X
        for _ in range(steps):
            motion.step(u)
            assert motion.status in (MotionStatus.OK, MotionStatus.LIMITED)
        worst_tilt = max(worst_tilt, *(np.arccos(np.clip(-tool_axis(p)[2], -1, 1)) for p in poses))
    assert errors[0] > 0.05 and errors[-1] < 1e-3
    assert worst_tilt < 0.05  # nothing asks the tools to turn: they stay down
