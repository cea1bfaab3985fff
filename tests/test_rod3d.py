"""The 3D discrete rod (controllers.rod3d) against analytic references, and its two-arm predictor's contract."""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from coiler.core.config import load_named
from coiler.core.constants import G_M_S2
from coiler.core.geometry import quat_matrix
from coiler.core.interfaces import Predictor
from coiler.core.schemas import FiberConfig
from coiler.core.types import Pose
from controllers.rod3d import Rod3DParams, Rod3DPredictor, Rod3DSim, RodState, _perpendicular, holonomy_gradient, twist_angle
from sim_rig.dual import catenary_points, catenary_sag_m, touching_catenary_points

FIBER = load_named(FiberConfig, "fibers", "fiber_0p6")
EI = FIBER.bending_stiffness_nm2
RHO_A = FIBER.mass_per_length_kg_m


def _resample(curve: np.ndarray, n: int) -> np.ndarray:
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))]
    sn = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(sn, s, curve[:, i]) for i in range(3)], 1)


def _state(nodes: np.ndarray, t0: np.ndarray, t1: np.ndarray, B: int = 1, v: np.ndarray | None = None) -> RodState:
    rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    x = np.vstack([nodes[0] - rest[0] * t0, nodes, nodes[-1] + rest[-1] * t1])
    X = torch.tensor(x).expand(B, -1, -1).clone()
    V = torch.zeros_like(X) if v is None else torch.tensor(v).expand_as(X).clone()
    return RodState(x=X, v=V, grip_m=torch.tensor(nodes[[0, -1]]).expand(B, -1, -1).clone(),
                    tangent=torch.tensor(np.stack([t0, t1])).expand(B, -1, -1).clone(),
                    twist_rad=torch.zeros(B, dtype=torch.float64))


def _unit(v):
    return v / np.linalg.norm(v)


def _settle(sim: Rod3DSim, st: RodState, ticks: int) -> RodState:
    for _ in range(ticks):
        st = sim.step(st, torch.zeros(st.x.shape[0], 12), 0.1, inertia=False)
    return st


def _params(bending: float, friction: float = 0.3) -> Rod3DParams:
    return Rod3DParams(bending, bending / 1.38, FIBER.youngs_modulus_pa * FIBER.area_m2, RHO_A, friction=friction,
                       radius_m=0.5 * FIBER.diameter_m)


def test_hanging_chain_matches_the_catenary():
    """A rod of negligible bending stiffness, released off its equilibrium, settles on the catenary."""
    start, end, L = np.array([-0.2, 0.3, 0.4]), np.array([0.2, 0.3, 0.4]), 0.6
    cat = _resample(catenary_points(start, end, L, 6000), 25)
    bump = np.sin(np.linspace(0.0, np.pi, 25))
    pert = cat + np.c_[0 * bump, 0.02 * bump, 0.03 * bump]
    t0, t1 = _unit(cat[1] - cat[0]), _unit(cat[-1] - cat[-2])
    rest = np.linalg.norm(np.diff(cat, axis=0), axis=1)
    sim = Rod3DSim(rest, _params(1e-7), 1, substeps=10, table_z_m=0.0)
    st = _settle(sim, _state(pert, t0, t1), 6)
    nodes = st.x[0, 1:-1].numpy()
    assert np.abs(nodes - cat).max() < 3e-4  # 24 segments: the catenary's discretisation error
    sag = start[2] - nodes[:, 2].min()
    assert sag == pytest.approx(catenary_sag_m(L, 0.4), abs=3e-4)
    # with the fiber's own EI the shape is stiffer than the chain: it sags less (an elastica, not a catenary)
    st_ei = _settle(Rod3DSim(rest, _params(EI), 1, substeps=10), _state(pert, t0, t1), 6)
    assert start[2] - st_ei.x[0, 1:-1, 2].min().item() < sag - 1e-3


def test_chain_on_the_table_matches_the_touching_catenary():
    """A 1.0 m chain hanging 0.4 m over a 0.4 m span lies partly on the (frictionless) table: two catenary arcs and a
    flat stretch, never below the table."""
    start, end, L, r = np.array([-0.2, 0.0, 0.4]), np.array([0.2, 0.0, 0.4]), 1.0, 0.5 * FIBER.diameter_m
    ref = _resample(touching_catenary_points(start, end, L, r, 6000), 41)
    guess = ref + np.c_[np.zeros((41, 2)), 0.03 * np.sin(np.linspace(0.0, np.pi, 41)) ** 2]  # lifted off the table
    rest = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    # EI 1e-9: the bending boundary layer at the touch-down, sqrt(EI / T), stays ~1 mm. A near-mechanism like this
    # chain is settled dynamically (heavy drag) — Newton steps of the statics diverge from 3 cm away — then statically.
    sim = Rod3DSim(rest, replace(_params(1e-9, friction=0.0), drag_1_s=20.0), 1, substeps=10, table_z_m=0.0)
    st = _state(guess, _unit(ref[1] - ref[0]), _unit(ref[-1] - ref[-2]))
    for _ in range(30):
        st = sim.step(st, torch.zeros(1, 12), 0.1, inertia=True)
    st = _settle(sim, st, 1)
    nodes = st.x[0, 1:-1].numpy()
    assert nodes[:, 2].min() >= r - 1e-9
    assert np.sum(nodes[:, 2] < r + 1e-6) >= 4  # the flat stretch lies on the table
    assert np.abs(nodes - ref).max() < 2e-4


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_cantilever_tip_deflection_matches_the_beam_formula(scale):
    """A horizontal 0.1 m cantilever under its weight (small load: w/L ~ 1 %): w = q L^4 / (8 EI)."""
    L, S = 0.1, 24
    sim = Rod3DSim(np.full(S, L / S), _params(EI * scale), 1, substeps=10, table_z_m=None, clamped_end=False)
    xs = np.linspace(0.0, L, S + 1)
    nodes = np.c_[xs, 0 * xs, 0 * xs + 0.5]
    st = _settle(sim, _state(nodes, np.array([1.0, 0, 0]), np.array([1.0, 0, 0])), 3)
    w = 0.5 - st.x[0, -2, 2].item()
    w_beam = RHO_A * G_M_S2 * L**4 / (8.0 * EI * scale)
    assert w == pytest.approx(w_beam, rel=5e-3)


@pytest.mark.parametrize("inertia", [True, False])
@pytest.mark.parametrize(("speed", "max_strain"), [(1.0, 5e-4), (0.25, 3e-5)])
def test_inextensible_when_the_grippers_move_fast(inertia, speed, max_strain):
    """Grippers pulled apart, swung and rolled for two ticks (speed 1: 0.2 m/s, 2 rad/s; 0.25: the MPC's range): the
    edges keep their rest lengths (the strain left is the axial linearisation's, ~ speed²)."""
    cat = _resample(catenary_points(np.array([-0.2, 0, 0.4]), np.array([0.2, 0, 0.4]), 0.6, 6000), 25)
    rest = np.linalg.norm(np.diff(cat, axis=0), axis=1)
    sim = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 1, substeps=10)
    st = _state(cat, _unit(cat[1] - cat[0]), _unit(cat[-1] - cat[-2]))
    u = speed * torch.tensor([[-0.1, 0.05, 0.1, 0.0, 2.0, 1.0, 0.1, -0.05, 0.0, 2.0, 0.0, -1.0]])
    for _ in range(2):
        st = sim.step(st, u, 0.1, inertia=inertia)
        ln = torch.linalg.norm(st.x[0, 2:-1] - st.x[0, 1:-2], dim=-1).numpy()
        assert np.abs(ln / rest - 1.0).max() < max_strain
    assert (st.grip_m[0, 1] - st.grip_m[0, 0]).norm().item() > 0.4 + 0.03 * speed  # they did pull apart


def test_rigid_translation_moves_the_rod_rigidly():
    """Both grippers translating at v: the quasi-static rod, and the dynamic rod already moving at v, translate by v dt
    (without air drag, which is not Galilean invariant: the air stands still)."""
    cat = _resample(catenary_points(np.array([-0.2, 0, 0.4]), np.array([0.2, 0, 0.4]), 0.6, 6000), 25)
    rest = np.linalg.norm(np.diff(cat, axis=0), axis=1)
    sim = Rod3DSim(rest, replace(_params(EI), drag_1_s=0.0), 1, substeps=10)
    st = _settle(sim, _state(cat, _unit(cat[1] - cat[0]), _unit(cat[-1] - cat[-2])), 4)  # its own equilibrium first
    v = np.array([0.03, -0.02, 0.01])
    u = torch.tensor([[*v, 0, 0, 0, *v, 0, 0, 0]])
    for inertia in (False, True):
        moving = RodState(st.x, torch.tensor(v).expand_as(st.x).clone(), st.grip_m, st.tangent, st.twist_rad)
        out = sim.step(moving, u, 0.1, inertia=inertia)
        np.testing.assert_allclose((out.x - st.x)[0].numpy(), np.tile(0.1 * v, (st.x.shape[1], 1)), atol=2e-6)


def test_holonomy_gradient_matches_finite_differences_of_the_twist():
    rng = np.random.default_rng(3)
    x = np.c_[np.linspace(0, 0.5, 12), 0.05 * np.sin(np.linspace(0, 3, 12)), 0.02 * np.cos(np.linspace(0, 4, 12))]
    x += 5e-3 * rng.normal(size=x.shape)
    d0, d1 = _perpendicular(_unit(x[1] - x[0])), _perpendicular(_unit(x[-1] - x[-2]))
    g = holonomy_gradient(torch.tensor(x)[None])[0].numpy()
    h = 1e-7
    for i in range(2, len(x) - 2):  # interior nodes: the end edges (and the material vectors on them) held
        for k in range(3):
            a, b = x.copy(), x.copy()
            a[i, k] += h
            b[i, k] -= h
            assert g[i, k] == pytest.approx((twist_angle(a, d0, d1) - twist_angle(b, d0, d1)) / (2 * h), abs=1e-5)


def test_tracked_twist_matches_the_geometric_twist_after_a_tick():
    """The twist carried through a tick (holonomy + the tools' roll) equals `twist_angle` of the final rod with the
    tools' material vectors rotated by the tick's rotations."""
    cat = _resample(catenary_points(np.array([-0.2, 0, 0.4]), np.array([0.2, 0, 0.4]), 0.6, 6000), 25)
    t0, t1 = _unit(cat[1] - cat[0]), _unit(cat[-1] - cat[-2])
    st = _state(cat, t0, t1)
    sim = Rod3DSim(np.linalg.norm(np.diff(cat, axis=0), axis=1), Rod3DParams.from_config(FIBER), 1, substeps=20)
    w0, w1 = np.array([0.5, -0.8, 0.3]), np.array([-0.4, 0.6, 0.9])
    d0, d1 = _perpendicular(t0), _perpendicular(t1)
    phi0 = twist_angle(st.x[0].numpy(), d0, d1)
    out = sim.step(st, torch.tensor([[0, 0, 0, *w0, 0.02, 0, 0.01, *w1]]), 0.1, inertia=False)
    R0, R1 = Rotation.from_rotvec(0.1 * w0).as_matrix(), Rotation.from_rotvec(0.1 * w1).as_matrix()
    phi1 = twist_angle(out.x[0].numpy(), R0 @ d0, R1 @ d1)
    assert out.twist_rad.item() == pytest.approx(phi1 - phi0, abs=2e-3)
    assert abs(phi1 - phi0) > 0.05


def test_parameters_are_differentiable():
    """d(sag)/d(EI) by autograd equals a finite difference: the step is differentiable in its material."""
    cat = _resample(catenary_points(np.array([-0.2, 0, 0.4]), np.array([0.2, 0, 0.4]), 0.6, 6000), 13)
    rest = np.linalg.norm(np.diff(cat, axis=0), axis=1)

    def sag(ei):
        sim = Rod3DSim(rest, _params(ei), 1, substeps=4)
        out = sim.step(_state(cat, _unit(cat[1] - cat[0]), _unit(cat[-1] - cat[-2])), torch.zeros(1, 12), 0.1, inertia=False)
        return out.x[0, 7, 2]

    ei = torch.tensor(EI, dtype=torch.float64, requires_grad=True)
    (g,) = torch.autograd.grad(sag(ei), ei)
    with torch.no_grad():
        fd = (sag(torch.tensor(EI * 1.01)) - sag(torch.tensor(EI * 0.99))) / (0.02 * EI)
    assert g.item() == pytest.approx(fd.item(), rel=1e-3)
    assert g.item() > 0  # stiffer: less sag


# ---------------------------------------------------------------------------------------------- the predictor
def _hanging_keypoints(jitter_m: float = 0.0, seed: int = 0):
    kp = _resample(catenary_points(np.array([-0.2, 0.3, 0.4]), np.array([0.2, 0.3, 0.4]), 0.6, 6000), 13)
    kp[1:-1] += jitter_m * np.random.default_rng(seed).normal(size=(11, 3))
    down0 = Rotation.from_euler("zy", [180, 180], degrees=True).as_quat()  # tool down, tool x pointing away from the fiber
    down1 = Rotation.from_euler("y", 180, degrees=True).as_quat()
    return kp, (Pose(kp[0].copy(), down0), Pose(kp[-1].copy(), down1))


def test_predictor_contract_and_rigid_translation():
    kp, poses = _hanging_keypoints(1e-3)
    p = Rod3DPredictor(FIBER)
    assert isinstance(p, Predictor) and p.n_u == 12 and p.N == 13
    p.set_grippers(poses)
    assert np.abs(p.predict(kp[None], np.zeros(12))).max() < 1e-12  # no twist, no motion (the drift is subtracted)
    v = np.array([0.02, -0.01, 0.015])
    np.testing.assert_allclose(p.predict(kp[None], np.r_[v, 0, 0, 0, v, 0, 0, 0]), np.tile(v, (13, 1)), atol=1e-6)
    u = np.r_[0.01, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.1]
    out = p.predict(kp[None], u, gripper_poses=poses)
    np.testing.assert_allclose(out[0], u[:3], atol=1e-9)  # the grip points move with their TCPs
    np.testing.assert_allclose(out[-1], u[6:9], atol=1e-9)
    assert np.abs(out[1:-1]).max() < 0.2  # bounded by the grippers' point speeds (≤ |v| + |ω| L)


def test_predictor_jacobian_matches_central_differences():
    kp, poses = _hanging_keypoints(1e-3, seed=1)
    p = Rod3DPredictor(FIBER)
    p.set_grippers(poses)
    u = np.r_[0.01, -0.005, 0.0, 0.05, 0.0, 0.1, -0.01, 0.0, 0.005, 0.0, -0.05, 0.0]
    f0, J = p.jacobian(kp[None], u)
    np.testing.assert_allclose(f0, p.predict(kp[None], u), atol=1e-12)
    Jc = np.zeros_like(J)
    for k in range(12):
        du = np.zeros(12)
        du[k] = 0.5 * p.fd_step[k]
        Jc[:, k] = (p.predict(kp[None], u + du) - p.predict(kp[None], u - du)).ravel() / (2 * du[k])
    scale = np.abs(Jc).max(axis=0)
    assert np.all(scale > 1e-3)  # every input moves the fiber (roll included, through the twist)
    assert np.abs(J - Jc).max(axis=0).max() < 0.02 * scale.max()
    assert np.all(np.abs(J - Jc).max(axis=0) < 0.05 * scale)


def test_predictor_twist_moves_the_fiber_out_of_plane():
    """Rolling a tool about its own clamp tangent acts only through the twist: without it the fiber does not move."""
    kp, poses = _hanging_keypoints()
    p, q = Rod3DPredictor(FIBER), Rod3DPredictor(FIBER, twist=False)
    for r in (p, q):
        r.set_grippers(poses)
        r.predict(kp[None], np.zeros(12))  # calibrates the grasp
    t0 = quat_matrix(poses[0].quaternion_xyzw / np.linalg.norm(poses[0].quaternion_xyzw)) @ p._grasp.tangent_tool[0]
    u = np.r_[0, 0, 0, 0.5 * t0, np.zeros(6)]
    assert np.abs(q.predict(kp[None], u)).max() < 1e-9
    v = p.predict(kp[None], u)
    assert np.abs(v[:, 1]).max() > 1e-4  # out of the hanging plane (y)
    assert np.abs(v[:, 1]).max() > 10 * np.abs(v[:, [0, 2]]).max()


def test_predictor_bad_input():
    kp, poses = _hanging_keypoints()
    p = Rod3DPredictor(FIBER)
    with pytest.raises(ValueError, match="gripper poses"):
        p.predict(kp[None], np.zeros(12))
    with pytest.raises(ValueError, match="2 gripper poses"):
        p.set_grippers(poses[:1])
    bad = kp.copy()
    bad[5] = bad[4]
    p.set_grippers(poses)
    with pytest.raises(ValueError, match="coincide"):
        p.predict(bad[None], np.zeros(12))


def test_predictor_grasp_is_calibrated_once_per_trial():
    """After the first call the clamp tangent follows the tool: the same keypoints with a tool rotated about z by 10°
    give a different prediction until reset()."""
    kp, poses = _hanging_keypoints()
    p = Rod3DPredictor(FIBER)
    u = np.r_[0.01, 0, 0, np.zeros(9)]
    base = p.predict(kp[None], u, gripper_poses=poses)
    rz = Rotation.from_euler("z", 10, degrees=True)
    turned = (Pose(poses[0].position_m, (rz * Rotation.from_quat(poses[0].quaternion_xyzw)).as_quat()), poses[1])
    assert np.abs(p.predict(kp[None], u, gripper_poses=turned) - base).max() > 1e-4
    p.reset()
    np.testing.assert_allclose(p.predict(kp[None], u, gripper_poses=turned), base, atol=1e-9)
    assert math.isfinite(float(np.abs(base).sum()))


def test_dynamic_predictor_with_history_velocity_translates_a_moving_fiber():
    """dynamic + velocity_from_history (m = 1): a fiber that moved by v dt over the last tick, grippers still at v, keeps
    moving at v (no air drag: Galilean invariance); from rest (m = 0) the middle lags in its pendulum swing across the span."""
    kp, poses = _hanging_keypoints(1e-3)
    v = np.array([0.02, -0.01, 0.015])
    params = replace(Rod3DParams.from_config(FIBER), drag_1_s=0.0)
    p = Rod3DPredictor(FIBER, dynamic=True, velocity_from_history=True, params=params)
    assert p.m == 1
    u = np.r_[v, 0, 0, 0, v, 0, 0, 0]
    out = p.predict(np.stack([kp - 0.1 * v, kp]), u, gripper_poses=poses)
    np.testing.assert_allclose(out, np.tile(v, (13, 1)), atol=2e-4)
    rest = Rod3DPredictor(FIBER, dynamic=True, params=params).predict(kp[None], u, gripper_poses=poses)
    assert abs(rest[6, 1]) < 0.95 * abs(v[1])  # the swing across the span (y) is the free, lagging mode
    with pytest.raises(ValueError, match="dynamic"):
        Rod3DPredictor(FIBER, velocity_from_history=True)


@pytest.mark.parametrize("clamped_end", [True, False])
def test_numpy_and_torch_backends_agree(clamped_end):
    """The predictor's numpy path and the differentiable torch path are the same arithmetic: a dynamic and a quasi-static
    tick of a 1.0 m fiber partly on the table (contact, friction, twist) agree to round-off."""
    start, end = np.array([-0.2, 0.0, 0.4]), np.array([0.2, 0.0, 0.4])
    nodes = _resample(touching_catenary_points(start, end, 1.0, 0.5 * FIBER.diameter_m, 6000), 25)
    st = _state(nodes, _unit(nodes[1] - nodes[0]), _unit(nodes[-1] - nodes[-2]), B=2)
    rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    u = np.array([[0.02, 0.01, -0.01, 0.2, -0.1, 0.3, -0.02, 0.0, 0.01, 0.0, 0.4, -0.2], [0.0] * 6 + [0.03, -0.02, 0.0, 0.1, 0.0, 0.0]])
    for inertia in (True, False):
        out = []
        for backend in ("torch", "numpy"):
            sim = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 2, substeps=5, clamped_end=clamped_end, backend=backend)
            conv = (lambda a: a) if backend == "torch" else (lambda a: a.numpy().copy())
            s = RodState(*(conv(a) for a in (st.x, st.v, st.grip_m, st.tangent, st.twist_rad)))
            r = sim.step(s, torch.tensor(u) if backend == "torch" else u, 0.1, inertia=inertia)
            out.append((np.asarray(r.x), np.asarray(r.twist_rad)))
        np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-12)
        np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-12)
        assert np.abs(out[1][0] - st.x.numpy()).max() > 1e-3  # it did move


def test_gradients_reach_every_material_parameter():
    """A dynamic tick of a fiber partly on the table under a twist: the final positions depend (finite, non-zero
    autograd gradients) on EI, GJ, ρA, the damping, the drag and the friction — what issue 13 identifies."""
    nodes = _resample(touching_catenary_points(np.array([-0.2, 0, 0.4]), np.array([0.2, 0, 0.4]), 1.0, 5e-4, 6000), 25)
    rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    names = ("bending_stiffness_nm2", "torsional_stiffness_nm2", "mass_per_length_kg_m", "damping_s", "drag_1_s", "friction")
    base = Rod3DParams.from_config(FIBER)
    leaves = {k: torch.tensor(float(getattr(base, k)), dtype=torch.float64, requires_grad=True) for k in names}
    sim = Rod3DSim(rest, replace(base, **leaves), 1, substeps=5)
    st = _state(nodes, _unit(nodes[1] - nodes[0]), _unit(nodes[-1] - nodes[-2]))
    out = sim.step(st, torch.tensor([[0.05, 0.03, 0.0, 0.5, 0.0, 0.5, -0.03, 0.02, 0.02, 1.0, 0.0, 0.0]]), 0.1)
    grads = torch.autograd.grad(out.x.square().sum(), list(leaves.values()))
    for name, g in zip(names, grads):
        assert torch.isfinite(g) and g.abs().item() > 0.0, name


def test_predictor_on_a_fiber_lying_partly_on_the_table():
    """The 1.0 m fiber between the reset grip points touches the table: predictions keep the lying markers on it."""
    fiber = load_named(FiberConfig, "fibers", "fiber_1p0")
    r = 0.5 * fiber.diameter_m
    kp = _resample(touching_catenary_points(np.array([-0.2, 0.3, 0.4]), np.array([0.2, 0.3, 0.4]), 1.0, r, 6000), 13)
    _, poses = _hanging_keypoints()
    poses = (Pose(kp[0], poses[0].quaternion_xyzw), Pose(kp[-1], poses[1].quaternion_xyzw))
    lying = kp[:, 2] < r + 1e-6
    assert lying.sum() >= 1
    for dynamic in (False, True):
        p = Rod3DPredictor(fiber, dynamic=dynamic)
        u = np.r_[0.02, 0.01, -0.02, 0.0, 0.2, 0.0, -0.02, 0.0, -0.02, 0.0, 0.0, 0.2]
        f0, J = p.jacobian(kp[None], u, gripper_poses=poses)
        assert np.isfinite(J).all() and np.isfinite(f0).all()
        assert np.all(kp[lying, 2] + 0.1 * f0[lying, 2] >= r - 1e-6)  # pushed down: the table holds them


def test_bench_rod3d_prints_its_figures_and_refuses_bad_input(capsys):
    import json

    from coiler.cli import main

    assert main(["bench", "rod3d", "--iterations", "1", "--warmup", "0", "--sub", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("predict_ms_median", "predict_cpu_ms_median", "jacobian_ms_median", "jacobian_ms_p95", "load_average_1min"):
        assert out[key] > 0.0 or key == "load_average_1min"
    assert out["rod_nodes"] == 13 and out["m"] == 0
    assert main(["bench", "rod3d", "--velocity-from-history"]) == 2
    assert "needs --dynamic" in capsys.readouterr().err
    assert main(["bench", "rod3d", "--fiber", "nope"]) == 2


def test_material_is_identifiable_from_a_trajectory():
    """Issue 13's use: EI and the drag of a rod are recovered by L-BFGS through the differentiable step from three ticks
    of a trajectory simulated with other values (1.6 EI, 3 /s), starting from the fiber file's."""
    cat = _resample(catenary_points(np.array([-0.2, 0, 0.4]), np.array([0.2, 0, 0.4]), 0.6, 6000), 13)
    rest = np.linalg.norm(np.diff(cat, axis=0), axis=1)
    base = Rod3DParams.from_config(FIBER)
    u = torch.tensor([[0.05, 0.03, 0.0, 0.5, 0.0, 0.5, -0.03, 0.02, 0.02, 1.0, 0.0, 0.0]])

    def trajectory(ei, drag):
        sim = Rod3DSim(rest, replace(base, bending_stiffness_nm2=ei, drag_1_s=drag), 1, substeps=5)
        st, xs = _state(cat, _unit(cat[1] - cat[0]), _unit(cat[-1] - cat[-2])), []
        for _ in range(3):
            st = sim.step(st, u, 0.1)
            xs.append(st.x)
        return torch.stack(xs)

    with torch.no_grad():
        observed = trajectory(torch.tensor(1.6 * EI), torch.tensor(3.0))
    theta = torch.zeros(2, dtype=torch.float64, requires_grad=True)  # log-scales of EI and the drag
    opt = torch.optim.LBFGS([theta], max_iter=30, line_search_fn="strong_wolfe")

    def loss():
        opt.zero_grad()
        value = 1e6 * (trajectory(EI * torch.exp(theta[0]), base.drag_1_s * torch.exp(theta[1])) - observed).square().sum()
        value.backward()
        return value

    opt.step(loss)
    assert torch.exp(theta[0]).item() == pytest.approx(1.6, rel=1e-3)
    assert base.drag_1_s * torch.exp(theta[1]).item() == pytest.approx(3.0, rel=1e-2)


def _flat_on_table(n: int = 19, L: float = 0.6, B: int = 1):
    """A gently curved fiber lying on the table (z = radius), clamped along its end tangents: numpy state + rest."""
    s = np.linspace(0.0, L, n)
    k = 2.0
    xy = np.c_[np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k]
    nodes = np.c_[xy, np.full(n, 0.5 * FIBER.diameter_m)]
    t0, t1 = _unit(nodes[1] - nodes[0]), _unit(nodes[-1] - nodes[-2])
    st = _state(nodes, t0, t1, B=B)
    rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    return RodState(*(a.numpy().copy() for a in (st.x, st.v, st.grip_m, st.tangent, st.twist_rad))), rest


def _planar_twists(B: int) -> np.ndarray:
    u = np.zeros((B, 12))
    u[:, 6:8], u[:, 11] = [0.03, -0.02], 0.3  # the gripper end: (vx, vy, ωz); the clip end still
    return u


def test_flat_rod_on_the_table_numpy_banded_and_torch_dense_agree():
    """The planar cell's use of the rod (no twist, on the table: pure_physical, synthetic data): the numpy banded solve
    and the torch dense solve agree to round-off, with inertia and quasi-static."""
    st, rest = _flat_on_table(B=2)
    u = _planar_twists(2)
    u[1] *= -0.5
    for inertia in (True, False):
        outs = []
        for backend in ("numpy", "torch"):
            sim = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 2, substeps=6, table_z_m=0.0, twist=False, backend=backend)
            conv = (lambda a: a.copy()) if backend == "numpy" else torch.tensor
            r = sim.step(RodState(*(conv(a) for a in (st.x, st.v, st.grip_m, st.tangent, st.twist_rad))), conv(u), 0.1,
                         inertia=inertia)
            outs.append(np.asarray(r.x))
        np.testing.assert_allclose(outs[0], outs[1], atol=1e-12)
        assert np.abs(outs[0] - st.x).max() > 1e-3  # it moved
        assert np.abs(outs[0][..., 2] - 0.5 * FIBER.diameter_m).max() < 1e-4  # and stays on the table


def test_straight_rod_at_rest_on_the_table_stays_at_rest():
    """Equilibrium: a straight fiber lying on the table between its clamps, weight carried by the table contact, under
    zero twist stays where it is (1e-9 m over a second) and on the table plane."""
    n, r = 19, 0.5 * FIBER.diameter_m
    nodes = np.c_[np.linspace(0.0, 0.6, n), np.zeros(n), np.full(n, r)]
    st = _state(nodes, np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))
    st = RodState(*(a.numpy().copy() for a in (st.x, st.v, st.grip_m, st.tangent, st.twist_rad)))
    rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    sim = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 1, substeps=6, table_z_m=0.0, twist=False, backend="numpy")
    x0 = st.x.copy()
    for _ in range(10):
        st = sim.step(st, np.zeros((1, 12)), 0.1, inertia=True)
    assert np.abs(st.x - x0).max() < 1e-9


def test_step_jacobian_matches_its_own_finite_differences():
    """The torch backend's autograd Jacobian of a dynamic tick (final node positions w.r.t. the gripper twist) equals
    central finite differences of the numpy backend to 1e-4 relative: the rod is smooth in the twist where the
    friction regularisation is (nodes sliding faster than v_eps)."""
    st, rest = _flat_on_table()
    u0 = _planar_twists(1)
    idx = [6, 7, 11]

    def numpy_tick(u):
        sim = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 1, substeps=6, table_z_m=0.0, twist=False, backend="numpy")
        s = RodState(*(a.copy() for a in (st.x, st.v, st.grip_m, st.tangent, st.twist_rad)))
        return sim.step(s, u, 0.1, inertia=True).x[0, 2:-2].ravel()

    sim_t = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 1, substeps=6, table_z_m=0.0, twist=False, backend="torch")

    def torch_tick(ui):
        u = torch.tensor(u0).clone()
        u[0, idx] = ui
        s = RodState(*(torch.tensor(a) for a in (st.x, st.v, st.grip_m, st.tangent, st.twist_rad)))
        return sim_t.step(s, u, 0.1, inertia=True).x[0, 2:-2].reshape(-1)

    J = torch.autograd.functional.jacobian(torch_tick, torch.tensor(u0[0, idx])).numpy()
    fd = np.zeros_like(J)
    for c, i in enumerate(idx):
        step = 1e-6 if i != 11 else 1e-5
        up, um = u0.copy(), u0.copy()
        up[0, i] += step
        um[0, i] -= step
        fd[:, c] = (numpy_tick(up) - numpy_tick(um)) / (2 * step)
    assert np.abs(J).max() > 1e-3
    np.testing.assert_allclose(J, fd, rtol=1e-4, atol=1e-4 * np.abs(J).max())


def test_the_structured_step_has_the_rods_bending_energy():
    """The structured predictor's rod step (`coiler.predictor.rod_step`, at marker resolution, per unit ρA) and this rod
    discretise the same bending energy E_b = EI Σ |e_i/l_i − e_{i−1}/l_{i−1}|² / (l_{i−1} + l_i): on a random 3D polyline
    with non-uniform rest lengths, ghosts in line with the end edges (no curvature at the clamps), the two quadratic
    forms give the same energy to round-off."""
    from coiler.predictor.rod_step import bending_matrix

    rng = np.random.default_rng(5)
    rest = rng.uniform(0.03, 0.07, 12)
    nodes = np.cumsum(np.vstack([np.zeros(3), rng.normal(size=(12, 3)) * rest[:, None]]), axis=0)
    x = np.vstack([2 * nodes[0] - nodes[1], nodes, 2 * nodes[-1] - nodes[-2]])  # ghost edges = the end edges
    sim = Rod3DSim(rest, Rod3DParams.from_config(FIBER), 1, table_z_m=None, twist=False, backend="numpy")
    e_rod = 0.5 * np.einsum("ic,ij,jc->", x, sim.Kb[0], x)
    kb = EI / RHO_A  # the structured step's θ: EI per unit ρA
    e_step = RHO_A * 0.5 * kb * np.einsum("ic,ij,jc->", nodes, bending_matrix(rest), nodes)
    assert e_rod > 0.0 and e_step == pytest.approx(e_rod, rel=1e-10)
