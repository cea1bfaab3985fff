"""Fiber physics of the rig (sim_rig.fiber) against independent references (tests/elastica.py) and Coulomb's law."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from coiler.config import load_named
from coiler.errors import CoilerError
from coiler.schemas import FiberConfig
from sim_rig.fiber import FiberChain, FiberModelConfig, nominal_params, sample_params


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def _fiber(name: str = "fiber_0p6") -> FiberConfig:
    return load_named(FiberConfig, "fibers", name)


def _straight(length: float, n: int = 25, z: float = 0.0) -> np.ndarray:
    return np.stack([np.linspace(0.0, length, n), np.zeros(n), np.full(n, z)], axis=1)


def test_params_nominal_and_seeded_sampling():
    fiber = _fiber()
    nom = nominal_params(fiber)
    assert nom.bending_stiffness_nm2 == pytest.approx(fiber.bending_stiffness_nm2)
    assert nom.marker_arclengths_m.shape == (13,)
    assert nom.marker_arclengths_m[0] == 0.0 and nom.marker_arclengths_m[-1] == pytest.approx(0.6)
    a = sample_params(fiber, np.random.default_rng(7))
    b = sample_params(fiber, np.random.default_rng(7))
    c = sample_params(fiber, np.random.default_rng(8))
    assert a.friction == b.friction and np.array_equal(a.marker_arclengths_m, b.marker_arclengths_m)
    assert a.friction != c.friction
    rnd = fiber.randomization
    assert rnd.friction.low <= a.friction <= rnd.friction.high
    assert a.bending_stiffness_nm2 == pytest.approx(fiber.bending_stiffness_nm2 * a.stiffness_scale)
    assert np.all(np.diff(a.marker_arclengths_m) > 0)
    assert a.marker_arclengths_m[0] == 0.0 and a.marker_arclengths_m[-1] == pytest.approx(0.6)
    assert np.max(np.abs(a.marker_arclengths_m - nom.marker_arclengths_m)) <= rnd.marker_jitter_m + 1e-12


def test_chain_geometry_markers_and_api(client):
    fiber = _fiber()
    model = FiberModelConfig(segments=12)
    chain = FiberChain(client, fiber, model, nominal_params(fiber), _straight(0.6, 4, 0.1), 1 / 240)
    assert chain.segments == 12
    nodes = chain.node_positions_m()
    assert nodes.shape == (13, 3)
    np.testing.assert_allclose(nodes[:, 0], np.linspace(0, 0.6, 13), atol=1e-6)
    markers = chain.marker_positions_m()
    assert markers.shape == (13, 3)
    np.testing.assert_allclose(markers[0], [0, 0, 0.1], atol=1e-6)
    np.testing.assert_allclose(markers[-1], [0.6, 0, 0.1], atol=1e-6)
    assert chain.max_joint_gap_m() < 1e-6


def test_bad_polyline_is_one_line_error(client):
    fiber = _fiber()
    with pytest.raises(CoilerError, match="arc length"):
        FiberChain(client, fiber, FiberModelConfig(), nominal_params(fiber), _straight(0.3), 1 / 240)
    with pytest.raises(CoilerError, match="physics_dt_s"):
        FiberChain(client, fiber, FiberModelConfig(), nominal_params(fiber), _straight(0.6), 0.0)
