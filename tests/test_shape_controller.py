"""The MPC shape controller on a known linear plant, and its safe reactions to model faults."""

import numpy as np

from coiler.core.config import config_root, load
from coiler.core.interfaces import Controller
from coiler.core.types import ControlTarget, Keypoints, Observation, SensorStatus
from controllers.config import MPCConfig
from controllers.jacobian_sources import ConstantJacobianSource
from controllers.shape_controller import MpcShapeController

N, D, NU = 13, 2, 3
S = np.linspace(0, 1, N)
J_PLANT = np.zeros((N * D, NU))
J_PLANT[0::2, 0] = S
J_PLANT[1::2, 1] = S  # keypoint i moves with fraction s_i of the gripper velocity


def _target(goal):
    return ControlTarget(S[:, None] * goal[None, :], np.ones(N), np.zeros(2), 0.6,
                         np.array([-1.0, -1.0]), np.array([1.0, 1.0]))


def _obs(x, u_prev):
    return Observation(Keypoints(x, np.ones(N), SensorStatus.OK, 0.0), np.stack([x, x]), np.r_[x[-1], 0.0], 0.0, u_prev, 0.0)


def _mpc_config():
    return load(MPCConfig, config_root() / "controllers" / "mpc.yaml")


def test_reaches_target_on_a_linear_plant_within_bounds():
    ctrl = MpcShapeController(ConstantJacobianSource(J_PLANT), _mpc_config(), N, D, NU)
    assert isinstance(ctrl, Controller)
    goal = np.array([0.30, 0.25])
    ctrl.reset(_target(goal))
    x = S[:, None] * np.array([[0.5, 0.0]])
    u = np.zeros(NU)
    for _ in range(150):
        dec = ctrl.step(_obs(x, u))
        assert dec.status == "ok"
        assert np.all(np.abs(dec.twist) <= ctrl.mpc.u_max + 1e-9)
        assert np.all(np.abs(dec.twist - u) <= ctrl.mpc.du_max + 1e-9)
        u = dec.twist
        x = x + 0.1 * (J_PLANT @ u).reshape(N, D)
    assert np.linalg.norm(x[-1] - goal) < 2e-3


class _Broken:
    def __init__(self, mode): self.mode = mode
    def reset(self): pass
    def probe(self, obs): return None

    def linearize(self, obs, u_ref):
        if self.mode == "raise":
            raise RuntimeError("boom")
        return np.full(N * D, np.nan), J_PLANT, {}


def test_model_faults_give_safe_decelerating_twist():
    for mode, status in (("raise", "model_error"), ("nan", "model_nan")):
        ctrl = MpcShapeController(_Broken(mode), _mpc_config(), N, D, NU)
        ctrl.reset(_target(np.array([0.3, 0.2])))
        u_prev = np.array([0.05, -0.05, 0.3])
        dec = ctrl.step(_obs(S[:, None] * np.array([[0.5, 0.0]]), u_prev))
        assert dec.status.startswith(status)
        assert np.all(np.abs(dec.twist) <= np.abs(u_prev)) and np.all(np.sign(dec.twist) * np.sign(u_prev) >= 0)
        assert np.all(np.abs(dec.twist) < np.abs(u_prev)) or np.all(dec.twist == 0)
