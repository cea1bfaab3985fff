"""Fiber physics of the rig (sim_rig.fiber) against independent references (tests/elastica.py) and Coulomb's law."""

from __future__ import annotations

import json

import elastica
import numpy as np
import pybullet as p
import pytest

from coiler import cli
from coiler.core.config import load_named
from coiler.core.errors import CoilerError
from coiler.core.schemas import FiberConfig
from sim_rig import validation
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
    assert fiber.friction * rnd.friction_scale.low <= a.friction <= fiber.friction * rnd.friction_scale.high
    assert a.friction == fiber.friction * a.friction_scale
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


# ---------------------------------------------------------------------------------------------- reference solutions
def test_elastica_references_match_bisshopp_drucker_and_each_other():
    # Bisshopp & Drucker (1945), tip-loaded cantilever: alpha -> (horizontal displacement, vertical deflection) / L
    table = {1.0: (0.05643, 0.30172), 2.0: (0.16064, 0.49346), 10.0: (0.55500, 0.81061)}
    for alpha, (dh, dv) in table.items():
        xs, ys = elastica.tip_load_shooting(alpha)
        xe, ye, _ = elastica.tip_load_elliptic(alpha)
        assert 1.0 - xs == pytest.approx(dh, abs=2e-5) and -ys == pytest.approx(dv, abs=2e-5)
        assert xs == pytest.approx(xe, abs=1e-9) and ys == pytest.approx(ye, abs=1e-9)
    # small loads: the linear beam (PL^3/3EI and wL^4/8EI)
    assert elastica.tip_load_shooting(1e-3)[1] == pytest.approx(-1e-3 / 3, rel=1e-4)
    assert elastica.self_weight_shooting(1e-3)[1] == pytest.approx(-1e-3 / 8, rel=1e-4)
    # self-weight, large sag (the two fibers' beta = 16.3 and 75.3): shooting and collocation agree
    for beta in (16.3, 75.3):
        xs, ys = elastica.self_weight_shooting(beta)
        xb, yb = elastica.self_weight_bvp(beta)
        assert xs == pytest.approx(xb, abs=1e-7) and ys == pytest.approx(yb, abs=1e-7)
        assert np.hypot(xs, ys) < 1.0  # inextensible: tip within reach
    assert validation.elastica_tip_load(10.0) == pytest.approx(elastica.tip_load_elliptic(10.0)[:2], abs=1e-9)


# ---------------------------------------------------------------------------------------------- statics
@pytest.mark.parametrize("name", ["fiber_0p6", "fiber_1p0"])
@pytest.mark.parametrize("alpha", [0.1, 1.0, 10.0])
def test_cantilever_matches_large_deflection_elastica(name, alpha):
    fiber = _fiber(name)
    res = validation.cantilever(fiber, FiberModelConfig(), alpha)
    x, y = elastica.tip_load_shooting(alpha)
    L = fiber.length_m
    err = np.hypot(res.tip_x_m - x * L, res.tip_y_m - y * L)
    assert res.settled
    assert abs(res.tip_z_m) < 1e-6  # stays in its plane
    assert err < 0.02 * L, f"tip error {100 * err / L:.3f} % of L"
    if alpha >= 1.0:  # and it is not the linear beam
        assert abs(res.tip_y_m - (-alpha * L / 3.0)) > 0.025 * L


def test_cantilever_uses_randomised_stiffness():
    fiber = _fiber()
    params = sample_params(fiber, np.random.default_rng(3))
    assert abs(params.stiffness_scale - 1.0) > 0.05
    res = validation.cantilever(fiber, FiberModelConfig(), 2.0, params=params)  # P from the sampled EI
    x, y = elastica.tip_load_shooting(2.0)
    assert np.hypot(res.tip_x_m - 0.6 * x, res.tip_y_m - 0.6 * y) < 0.02 * 0.6


@pytest.mark.parametrize("name", ["fiber_0p6", "fiber_1p0"])
def test_sag_under_self_weight_matches_elastica(name):
    fiber = _fiber(name)
    beta = fiber.mass_per_length_kg_m * validation.G_M_S2 * fiber.length_m**3 / fiber.bending_stiffness_nm2
    res = validation.sag(fiber, FiberModelConfig())
    x, y = elastica.self_weight_shooting(beta)
    L = fiber.length_m
    assert res.settled
    assert np.hypot(res.tip_x_m - x * L, res.tip_y_m - y * L) < 0.02 * L
    assert abs(res.tip_y_m - (-beta * L / 8.0)) > 0.5 * L  # far outside the linear theory


# ---------------------------------------------------------------------------------------------- on the table
@pytest.mark.parametrize("name, hz", [("fiber_0p6", 240.0), ("fiber_1p0", 240.0), ("fiber_0p6", 120.0), ("fiber_1p0", 120.0)])
def test_drag_then_compress_on_table(name, hz):
    """At the default 120 Hz (what the rig steps at) and at 240 Hz (the more accurate option)."""
    res = validation.drag(_fiber(name), FiberModelConfig(physics_hz=hz))
    assert res.finite
    assert res.max_joint_gap_m < 1e-4, f"joint gap {res.max_joint_gap_m * 1e3:.3f} mm"
    assert res.max_lift_m < 1e-3, f"lift-off {res.max_lift_m * 1e3:.3f} mm"
    assert res.min_height_m > 0.0  # never sinks its centre line into the table
    assert res.creep_m_s < 5e-4 and res.creep_final_m_s < 5e-4, f"creep {res.creep_m_s * 1e3:.3f} mm/s"


@pytest.mark.parametrize("direction_deg", [0.0, 45.0])
def test_segment_sticks_below_mu_m_g(direction_deg):
    res = validation.slide(_fiber(), FiberModelConfig(), force_ratio=0.9, direction_deg=direction_deg)
    assert abs(res.push_displacement_m) < 1e-5
    assert res.release_speed_m_s < 1e-4


@pytest.mark.parametrize("direction_deg", [0.0, 45.0])
def test_segment_slides_above_mu_m_g_with_coulomb_deceleration(direction_deg):
    res = validation.slide(_fiber(), FiberModelConfig(), force_ratio=2.0, direction_deg=direction_deg)
    mu_g = _fiber().friction * validation.G_M_S2  # the file's μ
    assert res.accel_m_s2 == pytest.approx(mu_g, rel=0.03)  # (2 - 1) mu g
    assert res.push_displacement_m == pytest.approx(0.5 * mu_g * 0.5**2, rel=0.03)
    assert res.decel_m_s2 == pytest.approx(mu_g, rel=0.03)
    # explicit time stepping stops v dt / 2 short of the continuous v^2 / (2 mu g)
    v, dt = res.release_speed_m_s, 1.0 / FiberModelConfig().physics_hz
    assert res.stop_distance_m == pytest.approx(v**2 / (2 * mu_g) - 0.5 * v * dt, rel=0.02)


def test_segment_just_above_mu_m_g_slides_diagonally():
    """Isotropic (cone) friction: a push of 1.2 mu m g at 45 deg slides (a friction pyramid would hold it)."""
    res = validation.slide(_fiber(), FiberModelConfig(), force_ratio=1.2, direction_deg=45.0)
    assert res.push_displacement_m == pytest.approx(0.5 * 0.2 * _fiber().friction * validation.G_M_S2 * 0.5**2, rel=0.05)


def test_effective_friction_with_a_non_unit_surface(client):
    """Bullet multiplies coefficients: on a surface with mu_s = 0.5 the fiber must still stick/slide at its own mu."""
    p.setGravity(0, 0, -validation.G_M_S2, physicsClientId=client)
    dt = 1 / 240  # the step counts below assume 240 Hz; the mechanism does not depend on the rate
    p.setTimeStep(dt, physicsClientId=client)
    plane = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client), physicsClientId=client)
    p.changeDynamics(plane, -1, lateralFriction=0.5, physicsClientId=client)
    fiber = _fiber().model_copy(update={"length_m": 0.05, "n_markers": 2})
    chain = FiberChain(client, fiber, FiberModelConfig(segments=2), nominal_params(fiber), _straight(0.05, 3, 5e-4), dt, fixed_start=False)
    chain.match_surface_friction(plane)
    f_seg = [r * fiber.friction * chain.segment_mass_kg * validation.G_M_S2 for r in (0.9, 1.5)]
    moved = []
    for f in f_seg:
        x0 = chain.node_positions_m()[:, 0].mean()
        for _ in range(120):
            chain.apply_forces()
            starts, rots = chain.segment_frames()
            for li, com in zip(chain._links, starts + rots[:, :, 2] * chain.segment_length_m / 2):
                p.applyExternalForce(chain.body_id, li, [f, 0, 0], com.tolist(), p.WORLD_FRAME, physicsClientId=client)
            p.stepSimulation(physicsClientId=client)
        moved.append(chain.node_positions_m()[:, 0].mean() - x0)
    assert abs(moved[0]) < 1e-5
    assert moved[1] == pytest.approx(0.5 * 0.5 * fiber.friction * validation.G_M_S2 * 0.5**2, rel=0.05)  # (1.5-1) mu g t^2/2


# ---------------------------------------------------------------------------------------------- the command
def test_validate_command_prints_json_and_rejects_bad_input(capsys):
    assert cli.main(["validate", "cantilever", "--length", "0.6", "--alpha", "1", "--segments", "12", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    x, y = elastica.tip_load_shooting(1.0)
    assert out["tip_x_m"] == pytest.approx(0.6 * x, abs=0.012) and out["tip_y_m"] == pytest.approx(0.6 * y, abs=0.012)
    assert out["segments"] == 12 and out["error_pct_of_length"] < 2.0
    for argv, fragment in (
        (["validate", "cantilever", "--length", "-1"], "length_m"),
        (["validate", "cantilever", "--fiber", "fiber_9"], "unknown fiber 'fiber_9'"),
        (["validate", "cantilever", "--alpha", "nan"], "--alpha"),
        (["validate", "cantilever", "--segments", "1"], "segments"),
    ):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert fragment in err and len(err.splitlines()) == 1


def test_world_clamp_follows_a_yawing_gripper(client):
    """The driven clamp (attach_end(-1, -1) + move_world_clamp) carries the end's position and orientation."""
    dt = 1 / FiberModelConfig().physics_hz  # the validated default rate the rig steps at
    p.setTimeStep(dt, physicsClientId=client)
    p.setGravity(0, 0, -validation.G_M_S2, physicsClientId=client)
    plane = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client), physicsClientId=client)
    fiber = _fiber()
    nodes = validation.arc_nodes(0.6, 0.45, 200, 5e-4)
    chain = FiberChain(client, fiber, FiberModelConfig(), nominal_params(fiber), nodes, dt)
    chain.match_surface_friction(plane)
    end0, q0 = chain.end_pose_world()
    chain.attach_end(-1, -1)
    rate = 0.5  # rad/s about the vertical through the end, for 1 s, while moving 5 cm along +y
    worst_gap, worst_angle = 0.0, 0.0
    for k in range(1, 241):
        t = k * dt
        yaw = p.getQuaternionFromEuler([0, 0, rate * t], physicsClientId=client)
        q = p.multiplyTransforms([0, 0, 0], yaw, [0, 0, 0], q0.tolist(), physicsClientId=client)[1]
        chain.move_world_clamp(end0 + [0, 0.05 * t, 0], q)
        chain.apply_forces()
        p.stepSimulation(physicsClientId=client)
        end, qe = chain.end_pose_world()
        worst_gap = max(worst_gap, float(np.linalg.norm(end - (end0 + [0, 0.05 * t, 0]))))
        dq = p.getDifferenceQuaternion(qe.tolist(), q, physicsClientId=client)
        worst_angle = max(worst_angle, 2 * np.arccos(min(1.0, abs(dq[3]))))
    assert worst_gap < 1e-4
    assert worst_angle < np.radians(0.5)
    assert chain.attachment_error_m() < 1e-4


def test_twisting_the_held_end_spreads_twist_by_joint_compliance(client):
    """End turned 0.5 rad about the fiber axis (no gravity): every inner joint takes the same twist, the clip joint
    (stiffness 2 GJ/l) half of it, they add up to the imposed turn, and nothing bends."""
    dt = 1 / FiberModelConfig().physics_hz  # the validated default rate the rig steps at
    p.setTimeStep(dt, physicsClientId=client)
    fiber = _fiber()
    chain = FiberChain(client, fiber, FiberModelConfig(segments=12), nominal_params(fiber), _straight(0.6, 13, 0.1), dt)
    end0, q0 = chain.end_pose_world()
    chain.attach_end(-1, -1)
    turn = 0.5
    for k in range(1, 1201):
        angle = turn * min(1.0, k / 240)
        q = p.multiplyTransforms([0, 0, 0], q0.tolist(), [0, 0, 0], p.getQuaternionFromAxisAngle([0, 0, 1], angle))[1]
        chain.move_world_clamp(end0, q)
        chain.apply_forces()
        p.stepSimulation(physicsClientId=client)
    states = p.getJointStatesMultiDof(chain.body_id, list(range(12)), physicsClientId=client)
    twist = np.array([2 * np.arctan2(s[0][2], s[0][3]) for s in states])
    bend = np.array([2 * np.arcsin(min(1.0, np.hypot(s[0][0], s[0][1]))) for s in states])
    assert twist.sum() == pytest.approx(turn, abs=2e-3)
    np.testing.assert_allclose(twist[1:], twist[1:].mean(), rtol=0.02)
    assert twist[0] == pytest.approx(0.5 * twist[1:].mean(), rel=0.03)
    assert bend.max() < 1e-3
    np.testing.assert_allclose(chain.node_positions_m()[:, :2], _straight(0.6, 13, 0.1)[:, :2], atol=1e-4)


def test_same_inputs_same_motion():
    """Determinism: two fresh worlds, same seeded parameters and clamp path, identical nodes bit for bit."""

    def run() -> np.ndarray:
        cid = p.connect(p.DIRECT)
        try:
            dt = 1 / 240  # step counts below assume 240 Hz
            p.setTimeStep(dt, physicsClientId=cid)
            p.setGravity(0, 0, -validation.G_M_S2, physicsClientId=cid)
            plane = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid)
            fiber = _fiber()
            params = sample_params(fiber, np.random.default_rng(11))
            chain = FiberChain(cid, fiber, FiberModelConfig(), params, validation.arc_nodes(0.6, 0.45, 200, 5e-4), dt)
            chain.match_surface_friction(plane)
            end0, q0 = chain.end_pose_world()
            chain.attach_end(-1, -1)
            for k in range(1, 121):
                chain.move_world_clamp(end0 + [0.0, 0.1 * k * dt, 0.0], q0)
                chain.apply_forces()
                p.stepSimulation(physicsClientId=cid)
            return chain.node_positions_m(), end0
        finally:
            p.disconnect(cid)

    (a, end0), (b, _) = run(), run()
    assert np.array_equal(a, b)
    assert np.linalg.norm(a[-1] - end0) == pytest.approx(0.05, abs=1e-3)  # the held end did move 5 cm
