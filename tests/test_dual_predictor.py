"""The two-arm cell's predictor data and physics: the 3D rod residual with gravity against a heavy elastica and a catenary,
on the rig's own hanging shapes; the random 12-D twist process and its guard; `coiler collect --cell dual`; the cell name."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from coiler.core.constants import G_M_S2
from coiler.predictor.dual_collect import DualLimits, DualTwistProcess, coverage_statistics, dual_control_layout, dual_guard
from coiler.predictor.manifest import cell_name
from coiler.predictor.physics_loss import RodParams, rod_residual

EI, RHO_A, L = 1.2e-4, 9.4e-4, 0.6  # the 0.6 m, 1 mm fiber: E 2.5 GPa, 1200 kg/m³
DOWN = (0.0, 0.0, -G_M_S2)


def heavy_elastica(theta0, kappa0, H, V0, n, yaw=0.4, origin=(0.1, 0.2, 0.45)):
    """(n, 3) markers at equal arc length on an exact equilibrium of the inextensible heavy elastica in a vertical plane
    turned by ``yaw`` about z: EI θ'' = −(cos θ·n_z − sin θ·n_x), n = (H, V0 + ρA g s) (force balance n' = ρA g ẑ),
    integrated from s = 0 (tangent angle θ0, curvature κ0) to 1e-12."""
    def f(s, y):
        _, _, th, k = y
        return [math.cos(th), math.sin(th), k, -(math.cos(th) * (V0 + RHO_A * G_M_S2 * s) - math.sin(th) * H) / EI]

    s = np.linspace(0.0, L, n)
    sol = solve_ivp(f, (0.0, L), [0.0, 0.0, theta0, kappa0], t_eval=s, rtol=1e-12, atol=1e-14, method="DOP853")
    x, z = sol.y[0], sol.y[1]
    return np.column_stack([x * math.cos(yaw), x * math.sin(yaw), z]) + np.asarray(origin)


def _rms_rho_a_g(X: np.ndarray, p: RodParams, solve_tension: bool = True) -> float:
    """RMS over the inner nodes of the static residual |R| / ρAg of one shape X (N, 3) held still."""
    x = torch.as_tensor(X[None], dtype=torch.float64)
    r = rod_residual(x, x, x, 0.1, p, solve_tension=solve_tension)
    return float((r.transverse.norm(dim=-1) / (p.mass_per_length_kg_m * G_M_S2)).pow(2).mean().sqrt())


@pytest.mark.parametrize("shape", [(-1.0, 6.0, 0.004, -0.003), (-1.2, 3.0, 0.002, -0.002)])
def test_the_3d_residual_with_gravity_vanishes_on_a_heavy_elastica_at_second_order(shape):
    """A hanging elastic fiber is in equilibrium with its weight through bending and tension: the residual with gravity
    (tension eliminated) goes to zero as h² with the marker spacing, without gravity (or with it reversed) it does not."""
    with_g = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, gravity_m_s2=DOWN)
    no_g = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A)
    up = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, gravity_m_s2=(0.0, 0.0, G_M_S2))
    errs = [_rms_rho_a_g(heavy_elastica(*shape, n=n), with_g) for n in (13, 25, 49)]
    assert errs[0] < 0.3  # the fiber's own 13 markers: within 0.3 ρAg of the weight
    assert errs[1] < 0.35 * errs[0] and errs[2] < 0.35 * errs[1]  # second order in the spacing (ratio 1/4)
    assert errs[2] < 0.02
    for n in (13, 49):
        X = heavy_elastica(*shape, n=n)
        assert _rms_rho_a_g(X, no_g) > 0.4 and _rms_rho_a_g(X, up) > 1.0


def test_a_catenary_is_balanced_by_tension_alone_when_bending_is_negligible():
    """EI → 0: the analytic catenary z = a cosh(x/a) carries its weight by tension only; with the tension eliminated the
    residual is ~0, with T ≡ 0 the whole weight (1 ρAg per node) is left."""
    a, n = 0.15, 25
    s = np.linspace(-0.35, 0.35, 4001)  # arc length of a catenary: a sinh(x/a); markers at equal arc length
    x_of = np.interp(np.linspace(a * math.sinh(s[0] / a), a * math.sinh(s[-1] / a), n), a * np.sinh(s / a), s)
    X = np.column_stack([x_of * math.cos(0.3), x_of * math.sin(0.3), 0.5 + a * np.cosh(x_of / a)])
    p = RodParams(bending_stiffness_nm2=1e-12, mass_per_length_kg_m=RHO_A, gravity_m_s2=DOWN)
    assert _rms_rho_a_g(X, p) < 0.01
    assert _rms_rho_a_g(X, p, solve_tension=False) == pytest.approx(1.0, rel=1e-3)


@pytest.fixture(scope="module")
def hanging_shapes():
    """The two-arm rig's quasi-static hanging fiber (nominal fiber_0p6, settled 3 s) at spans 0.30 and 0.40 m."""
    from sim_rig.dual import DualArmRig
    from sim_rig.dual_config import load_dual_rig_config

    shapes = []
    for span in (0.30, 0.40):
        cfg = load_dual_rig_config(None).model_copy(update={"span_m": span, "settle_s": 3.0, "randomize": False})
        rig = DualArmRig.from_names(fiber="fiber_0p6", rig_config=cfg)
        try:
            rig.reset(0)
            shapes.append(np.asarray(rig.truth().keypoints_m, float))
        finally:
            rig.close()
    return shapes


def test_the_residual_is_small_on_the_rigs_hanging_shapes(hanging_shapes):
    """On the rig's own hanging fiber (true keypoints, nominal EI and ρA, gravity −z, tension eliminated) every inner
    node's residual stays below 1 ρAg — well inside the training loss's 3 ρAg allowance — while a stiffness 10× off leaves
    several times more. (The shape is bending-dominated: the bending length (EI/ρAg)^(1/3) = 0.235 m is close to the
    sag, so the static shape barely tells the sign of gravity; the heavy-elastica test above checks that term.)"""
    from dataclasses import replace

    from coiler.core.config import load_named
    from coiler.core.schemas import FiberConfig

    fiber = load_named(FiberConfig, "fibers", "fiber_0p6").model_dump()
    p = RodParams.from_fiber(fiber, gravity_m_s2=DOWN, friction=0.0)
    stiff = replace(p, bending_stiffness_nm2=10.0 * p.bending_stiffness_nm2)
    for X in hanging_shapes:
        x = torch.as_tensor(X[None], dtype=torch.float64)
        node = rod_residual(x, x, x, 0.1, p).transverse.norm(dim=-1)[0] / (p.mass_per_length_kg_m * G_M_S2)
        assert float(node.max()) < 1.0
        assert _rms_rho_a_g(X, stiff) > 3.0 * _rms_rho_a_g(X, p)


# ------------------------------------------------------------------------------------------------ twist process
def _two_grips(dist, centre=(0.0, 0.3, 0.35)):
    c = np.asarray(centre, float)
    return np.stack([c - [0.5 * dist, 0, 0], c + [0.5 * dist, 0, 0]])


def test_the_guard_removes_motion_beyond_the_distance_bounds_and_keeps_motion_back():
    lim = DualLimits()
    zero = np.zeros((2, 3))
    pos = _two_grips(lim.dist_max_frac * L - 1e-3)
    apart = np.array([-0.05, 0, 0, 0, 0, 0, 0.05, 0.01, 0, 0, 0, 0])
    g = dual_guard(apart, pos, zero, L, lim, 0.1).reshape(2, 6)
    assert g[1, 0] - g[0, 0] == pytest.approx(0.0, abs=1e-12)  # no separation along the chord
    assert g[1, 1] == pytest.approx(0.01)  # sideways motion kept
    together = dual_guard(-apart, pos, zero, L, lim, 0.1).reshape(2, 6)
    np.testing.assert_allclose(together[:, :3], -apart.reshape(2, 6)[:, :3])  # moving back in is untouched
    close = _two_grips(lim.dist_min_frac * L + 1e-3)
    g = dual_guard(-apart, close, zero, L, lim, 0.1).reshape(2, 6)
    assert g[1, 0] - g[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_the_guard_keeps_floor_sides_bases_cone_and_speed():
    lim = DualLimits()
    pos = _two_grips(0.3, centre=(0.0, 0.3, lim.z_min_m + 1e-3))
    down = np.array([0, 0, -0.05, 0, 0, 0, 0, 0, -0.05, 0, 0, 0.0])
    assert np.all(dual_guard(down, pos, np.zeros((2, 3)), L, lim, 0.1).reshape(2, 6)[:, 2] == 0.0)
    near_mid = np.array([[-lim.separation_m - 1e-3, 0.3, 0.3], [0.2, 0.3, 0.3]])
    cross = np.array([0.05, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0])
    assert dual_guard(cross, near_mid, np.zeros((2, 3)), L, lim, 0.1)[0] == 0.0  # arm 0 stays on its side
    by_base = np.array([[-0.6 + lim.base_keepout_m + 1e-3, 0.3, 0.3], [0.2, 0.3, 0.3]])
    toward = np.array([-0.05, 0.02, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0])
    g = dual_guard(toward, by_base, np.zeros((2, 3)), L, lim, 0.1)
    assert g[0] == pytest.approx(0.0, abs=1e-12) and g[1] == pytest.approx(0.02)  # radial part toward base 0 removed
    tilted = np.array([[0.0, lim.cone_rad - 1e-3, 0.0], [0.0, 0.0, 0.0]])
    more = np.array([0, 0, 0, 0.1, 0.3, 0, 0, 0, 0, 0, 0, 0.0])
    g = dual_guard(more, pos + [0, 0, 0.2], tilted, L, lim, 0.1)
    assert g[4] == pytest.approx(0.0) and g[3] == pytest.approx(0.1)  # no further tilt, the other axis kept
    fast = np.array([1.0, 1.0, 0, 3.0, 0, 0, 0, 0, 0, 0, 0, 0])
    g = dual_guard(fast, pos + [0, 0, 0.2], np.zeros((2, 3)), L, lim, 0.1).reshape(2, 6)
    assert np.linalg.norm(g[0, :3]) <= lim.speed_max_m_s + 1e-12 and np.linalg.norm(g[0, 3:]) <= lim.rate_max_rad_s + 1e-12


def test_the_twist_process_explores_within_the_limits_on_kinematic_grippers():
    """Integrated kinematically for 3 000 ticks, both grippers stay inside every limit (up to one tick's motion) and
    the process covers slack and stretched distances, heights and tool tilts (it spreads the training samples)."""
    lim = DualLimits()
    rng = np.random.default_rng(3)
    pos = np.array([[-0.2, 0.3, 0.4], [0.2, 0.3, 0.4]])
    rot = np.stack([Rotation.from_euler("x", 180, degrees=True).as_matrix()] * 2)
    start = rot.copy()
    proc = DualTwistProcess(L, lim, rng, start)
    dist, z, tilt = [], [], []
    step = lim.speed_max_m_s * 0.1
    for _ in range(3000):
        u = proc.step(pos, rot).reshape(2, 6)
        pos = pos + 0.1 * u[:, :3]
        rot = np.stack([Rotation.from_rotvec(0.1 * u[k, 3:]).as_matrix() @ rot[k] for k in range(2)])
        dist.append(np.linalg.norm(pos[1] - pos[0]))
        z.append(pos[:, 2].min())
        tilt.append(max(np.linalg.norm(Rotation.from_matrix(rot[k] @ start[k].T).as_rotvec()) for k in range(2)))
        assert pos[0, 0] <= -lim.separation_m + step and pos[1, 0] >= lim.separation_m - step
        for k in range(2):
            assert min(math.dist(pos[k, :2], b) for b in lim.base_xy_m) >= lim.base_keepout_m - 2 * step
    dist, z, tilt = map(np.asarray, (dist, z, tilt))
    assert dist.max() <= lim.dist_max_frac * L + 2 * step and dist.min() >= lim.dist_min_frac * L - 2 * step
    assert z.min() >= lim.z_min_m - step and tilt.max() <= lim.cone_rad + 0.1 * lim.rate_max_rad_s
    assert dist.max() - dist.min() > 0.25 * L and z.max() - z.min() > 0.15 and tilt.max() > 0.3


# ------------------------------------------------------------------------------------------------ collection
@pytest.fixture(scope="module")
def small_dataset():
    from coiler.core.config import load_named
    from coiler.core.schemas import FiberConfig
    from coiler.predictor.dual_collect import collect_dual

    fiber = load_named(FiberConfig, "fibers", "fiber_0p6")
    return fiber, collect_dual(fiber, 2, 12, seed=5, perception="noise", noise_m=0.0, progress=False, min_ticks=5)


def test_collect_dual_records_3d_keypoints_two_twists_and_both_tcp_poses(small_dataset, tmp_path):
    from coiler.predictor.dataset import read_dataset, write_dataset

    fiber, (meta, trajs) = small_dataset
    ds = read_dataset(write_dataset(tmp_path / "d.h5", meta, trajs))  # the format's checks pass, and it round-trips
    assert ds.meta == meta
    assert (meta.N, meta.d, meta.n_u, meta.fixed_nodes) == (13, 3, 12, ())
    assert meta.control_layout == dual_control_layout(13) and meta.gravity_m_s2 == DOWN
    assert cell_name(meta.d, meta.n_u, list(meta.control_layout), meta.N) == "dual_two_arm"
    assert len(trajs) == 2
    for tr in trajs.values():
        assert tr.keypoints_m.shape == (13, 13, 3) and tr.gripper_pose.shape == (13, 2, 7) and tr.controls.shape == (13, 12)
        np.testing.assert_allclose(tr.keypoints_m, tr.keypoints_true_m)  # noise 0
        # the fiber's ends are held at the TCPs (from the joint states + kinematics, not the simulator)
        assert np.abs(tr.keypoints_true_m[:, [0, -1]] - tr.gripper_pose[:, :, :3]).max() < 2e-3
        assert np.all(np.abs(tr.controls[:-1]).max(axis=0) > 0) and not np.any(tr.controls[-1])
        # the recorded TCP motion follows the commanded linear velocities (a tick later: the jerk-limited motion lags)
        moved = np.diff(tr.gripper_pose[:, :, :3], axis=0) / 0.1
        commanded = tr.controls[:-1].reshape(-1, 2, 6)[:, :, :3]
        assert np.corrcoef(moved[1:].ravel(), commanded[:-1].ravel())[0, 1] > 0.7
        d = np.linalg.norm(tr.gripper_pose[:, 1, :3] - tr.gripper_pose[:, 0, :3], axis=1)
        assert d.max() < 0.9 * fiber.length_m


def test_a_dual_trajectory_depends_only_on_seed_and_index(small_dataset):
    from coiler.predictor.dual_collect import _Collector, _Spec

    fiber, (_, trajs) = small_dataset
    c = _Collector(_Spec(fiber, 12, 5, 0.0, True, "noise", 5))
    try:
        again, _ = c.trajectory(1)
    finally:
        c.close()
    np.testing.assert_array_equal(again["traj_00001"].keypoints_m, trajs["traj_00001"].keypoints_m)
    np.testing.assert_array_equal(again["traj_00001"].controls, trajs["traj_00001"].controls)


def test_cell_names_of_the_two_arm_layout_and_the_planar_one_are_distinct():
    assert cell_name(3, 12, list(dual_control_layout(13)), 13) == "dual_two_arm"
    assert cell_name(2, 3, [{"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"}], 13) == "planar_one_arm"
    swapped = [{**g, "node": 12 - g["node"]} for g in dual_control_layout(13)]
    assert cell_name(3, 12, swapped, 13) != "dual_two_arm"  # arm 0 must drive marker 0


@pytest.mark.parametrize("argv, needle", [
    (["collect", "--cell", "dual", "--from-npz", "x.npz", "--out", "o.h5"], "--cell dual"),
    (["collect", "--cell", "dual", "--calibration", "c.json", "--out", "o.h5"], "--calibration"),
])
def test_collect_dual_bad_input_is_one_line_exit_2(argv, needle, tmp_path, monkeypatch, capsys):
    from coiler.cli import main

    monkeypatch.chdir(tmp_path)
    for name in ("x.npz", "c.json"):
        (tmp_path / name).write_bytes(b"0")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_coverage_statistics_reads_distances_rotations_and_correlation():
    """Known poses: grippers 0.3 m then 0.12 m apart on a 0.6 m fiber, arm 1 turned 0.7 rad, arm commands uncorrelated."""
    T = 50
    pose = np.zeros((T, 2, 7))
    pose[:, 0, :3] = [-0.15, 0.3, 0.4]
    pose[:, 1, :3] = [0.15, 0.3, 0.4]
    pose[T // 2:, 1, 0] = -0.03  # 0.12 m apart
    pose[:, 0, 3:] = [0.0, 0.0, 0.0, 1.0]
    pose[:, 1, 3:] = Rotation.from_rotvec(np.outer(np.linspace(0.0, 0.7, T), [1.0, 0.0, 0.0])).as_quat()
    rng = np.random.default_rng(0)
    tr = SimpleNamespace(gripper_pose=pose, controls=rng.normal(size=(T, 12)))
    ds = SimpleNamespace(meta=SimpleNamespace(fiber={"length_m": 0.6}), trajectories={"a": tr})
    st = coverage_statistics(ds)
    assert st["gripper_distance_fraction_min"] == pytest.approx(0.2)
    assert st["share_below_0p25_length"] == pytest.approx(0.5)
    assert st["tool_rotation_rad_max"] == pytest.approx(0.7, abs=1e-6)
    assert max(abs(c) for c in st["arm_command_correlation"]) < 0.4  # 49 independent draws
