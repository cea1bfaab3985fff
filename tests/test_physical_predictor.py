"""The pure-physical baseline model: no motion without a twist, the gripper keypoint follows the twist, J is consistent."""

import numpy as np

from coiler.core.config import load_named
from coiler.core.interfaces import Predictor
from coiler.core.schemas import FiberConfig
from controllers.rod_model import PhysicalRodPredictor


def _arc(k=2.5, L=0.6):
    s = np.linspace(0, L, 13)
    kp = np.c_[np.sin(k * s) / k, (1 - np.cos(k * s)) / k]
    return np.stack([kp, kp])


def test_physical_rod_predictor():
    p = PhysicalRodPredictor(load_named(FiberConfig, "fibers", "fiber_0p6"))
    assert isinstance(p, Predictor)
    h = _arc()
    assert np.abs(p.predict(h, np.zeros(3))).max() < 1e-12
    u = np.array([0.02, -0.01, 0.1])
    v = p.predict(h, u)
    np.testing.assert_allclose(v[-1], u[:2], atol=1e-9)  # the gripper marker moves with the TCP
    assert np.abs(v[0]).max() < 1e-9  # the clip does not move
    assert np.all(np.linalg.norm(v, axis=1) <= np.linalg.norm(u[:2]) * 3)
    f0, J = p.jacobian(h, u)
    np.testing.assert_allclose(f0, v, atol=1e-12)
    du = np.array([0.0, 0.004, 0.0])
    np.testing.assert_allclose(p.predict(h, u + du).ravel(), (f0.ravel() + J @ du), atol=2e-4)
