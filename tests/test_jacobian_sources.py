"""Model sources for the shape controller: probing + Broyden recover a known linear plant; residual corrects a wrong model."""

import numpy as np

from coiler.core.types import Keypoints, Observation, SensorStatus
from controllers.jacobian_sources import BroydenJacobian, OnlineJacobianSource, ResidualSource, fit_constant_jacobian

RNG = np.random.default_rng(3)
N, D, NU, DT = 13, 2, 3, 0.1
J_TRUE = RNG.normal(size=(N * D, NU))


def _obs(history, prev_u):
    kp = Keypoints(history[-1], np.ones(N), SensorStatus.OK, 0.0)
    return Observation(kp, history, np.zeros(3), 0.0, prev_u, 0.0)


def _simulate(source, steps, policy):
    x = np.zeros((N, D))
    hist = [x.copy(), x.copy()]
    u_prev = np.zeros(NU)
    for _ in range(steps):
        obs = _obs(np.stack(hist[-2:]), u_prev)
        u = source.probe(obs)
        if u is None:
            source.linearize(obs, u_prev)
            u = policy()
        x = x + DT * (J_TRUE @ u).reshape(N, D)
        hist.append(x.copy())
        u_prev = u
    return source


def test_probing_recovers_linear_plant_exactly():
    src = OnlineJacobianSource(N * D, NU, DT, probe_twist=np.array([0.02, 0.02, 0.2]), probe_ticks=2)
    _simulate(src, 2 * NU * 2 + 1, lambda: np.zeros(NU))
    np.testing.assert_allclose(src.est.J, J_TRUE, atol=1e-9)


def test_broyden_converges_from_zero():
    est = BroydenJacobian(N * D, NU, gain=0.5)
    for _ in range(400):
        u = RNG.normal(size=NU)
        est.update(u, J_TRUE @ u)
    assert np.abs(est.J - J_TRUE).max() < 1e-3


class _WrongPredictor:
    m = 1

    def __init__(self, factor):
        self.factor = factor

    def jacobian(self, history, control):
        return self.factor * J_TRUE @ control, self.factor * J_TRUE


def test_residual_source_bounds_its_correction():
    src = ResidualSource(_WrongPredictor(-1.0), N * D, NU, DT, scale=np.ones(NU), gain=0.5, max_ratio=0.3)
    _simulate(src, 200, lambda: RNG.normal(size=NU))
    _, J, _ = src.linearize(_obs(np.zeros((2, N, D)), np.zeros(NU)), np.zeros(NU))
    assert np.linalg.norm(J - (-J_TRUE)) <= 0.3 * np.linalg.norm(J_TRUE) + 1e-9


def test_residual_source_learns_the_missing_fifth():
    src = ResidualSource(_WrongPredictor(0.8), N * D, NU, DT, scale=np.ones(NU), gain=0.5)
    _simulate(src, 400, lambda: RNG.normal(size=NU))
    u_ref = RNG.normal(size=NU)
    f0, J, _ = src.linearize(_obs(np.zeros((2, N, D)), np.zeros(NU)), u_ref)
    assert np.abs(J - J_TRUE).max() < 1e-2
    np.testing.assert_allclose(f0, J_TRUE @ u_ref, atol=3e-2)


def test_constant_fit_is_least_squares():
    U = RNG.normal(size=(200, NU))
    np.testing.assert_allclose(fit_constant_jacobian(U @ J_TRUE.T, U), J_TRUE, atol=1e-6)
