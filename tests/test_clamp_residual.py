"""Clamp boundary conditions of the rod residual against small-deflection Euler–Bernoulli cantilevers.

A cantilever of length L clamped at s = 0 with its clamp rotated by θ (tangent (1, θ) to first order) and loaded by its
own weight q = ρAg has the exact small-deflection shape w(s) = θ·s − q·s²(6L² − 4Ls + s²)/(24 EI) (EI w'''' = −q,
w(0) = 0, w'(0) = θ, w''(L) = w'''(L) = 0). Its residual, the clamp's neighbour included, must vanish up to the
second-order terms that small-deflection theory drops (θ², (qL³/EI)²); the same shape judged against a clamp
rotated otherwise (a wrong tangent) must not: the balance next to the clamp then misses EI·4δ/h³.
"""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from coiler.predictor.clamps import clamp_tangents, tool_frame_tangents
from coiler.predictor.dataset import DatasetMeta, Trajectory
from coiler.predictor.physics_loss import G_M_S2, ClampTangents, RodParams, physics_loss_rollout, residual_rows, rod_residual, rod_residual_incremental

# The fiber's weight (1 mm, 1.2 g/cm³) on a rod 1000x stiffer than the fiber, so that the deflection is small (tip sag
# qL⁴/8EI = 1.2 mm; the fiber itself would sag 1.2 m, far outside small-deflection theory); 13 markers.
EI, RHO_A, L, N = 0.1227, 9.42e-4, 0.6, 13
Q = RHO_A * G_M_S2  # weight per length, the residual's unit


def cantilever(theta_y: float, theta_z: float = 0.0, d: int = 2, load: float = Q) -> torch.Tensor:
    """(1, N, d) markers of the clamped cantilever along x: deflection θ·s sideways (y) and sag under ``load`` in the
    gravity direction (the last axis, −y in 2D, −z in 3D) with the clamp tilted θ_z toward it."""
    s = torch.linspace(0.0, L, N, dtype=torch.float64)
    sag = load * s**2 * (6 * L**2 - 4 * L * s + s**2) / (24 * EI)
    if d == 2:
        return torch.stack([s, theta_y * s - sag], -1).unsqueeze(0)
    return torch.stack([s, theta_y * s, theta_z * s - sag], -1).unsqueeze(0)


def unit(*v: float) -> torch.Tensor:
    t = torch.tensor([v], dtype=torch.float64)
    return t / t.norm()


def params(d: int) -> RodParams:
    g = (0.0, -G_M_S2) if d == 2 else (0.0, 0.0, -G_M_S2)
    return RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, gravity_m_s2=g)


def static_residual(x: torch.Tensor, clamps: ClampTangents | None, d: int, solve_tension: bool = True) -> torch.Tensor:
    """Per-row residual norm / ρAg of a shape at rest (x(t−1) = x(t) = x(t+1))."""
    res = rod_residual(x, x, x, 0.1, params(d), solve_tension=solve_tension, clamps=clamps)
    return res.transverse.norm(dim=-1)[0] / Q


def test_the_analytic_cantilever_is_in_balance_up_to_its_clamp():
    theta = 0.005
    x = cantilever(theta)
    r = static_residual(x, ClampTangents(start=unit(1.0, theta)), 2)
    assert residual_rows(N, ClampTangents(start=unit(1.0, theta))) == (1, N - 3)
    assert r.shape == (N - 3,)  # rows 1..N−3: the clamp's neighbour is in
    assert float(r.max()) < 0.05, r  # second-order terms only (θ², the sag's slope²)
    # the ghost closes the stencil exactly for the quartic: without tension (the plain beam) the transverse (y) balance
    # holds too (the axial part is the tension's: x = s is not arc length to second order)
    res = rod_residual(x, x, x, 0.1, params(2), solve_tension=False, clamps=ClampTangents(start=unit(1.0, theta)))
    assert float(res.transverse[0, :, 1].abs().max() / Q) < 0.05


@pytest.mark.parametrize("delta", [0.005, -0.01])
def test_a_wrong_clamp_tangent_is_charged_next_to_the_clamp(delta):
    theta = 0.005
    x = cantilever(theta)  # the shape of a clamp at θ ...
    wrong = ClampTangents(start=unit(1.0, theta + delta))  # ... judged against one at θ + δ
    h = L / (N - 1)
    expected = 4 * EI * abs(delta) / h**3 / Q  # the ghost moves by 4h·δ; D4 at node 1 carries it with weight 1/h⁴
    beam = rod_residual(x, x, x, 0.1, params(2), solve_tension=False, clamps=wrong).transverse[0] / Q
    assert float(beam[0, 1].abs()) == pytest.approx(expected, rel=0.05)
    assert float(beam[1:, 1].abs().max()) < 0.05  # the plain beam's inner rows do not see the clamp
    r = static_residual(x, wrong, 2)  # with the tension eliminated (least squares) a little of it spreads inward
    assert float(r[0]) > 0.9 * expected > 1000.0
    assert float(r[0]) > 50 * float(r[1:].max())


def test_an_unrotated_shape_under_a_rotated_clamp_is_not_in_balance():
    """The shape of the clamp at rest (θ = 0) while the tool has turned 0.05 rad: the old residual, without the clamp's
    tangent, cannot tell; the clamped one charges the row next to the clamp."""
    x = cantilever(0.0)
    old = static_residual(x, None, 2)
    new = static_residual(x, ClampTangents(start=unit(1.0, 0.05)), 2)
    assert float(old.max()) < 0.05  # rows 2..N−3 only: the rotated clamp is invisible
    assert float(new[0]) > 1000.0


def test_3d_cantilever_both_ends_and_the_mirror_ghost():
    """3D, clamp yawed and pitched; the same beam reversed puts the clamp at node N−1 (tangent along increasing index)."""
    ty, tz = 0.006, -0.004
    x = cantilever(ty, tz, d=3)
    t0 = unit(1.0, ty, tz)
    r = static_residual(x, ClampTangents(start=t0), 3)
    assert float(r.max()) < 0.05
    xr = x.flip(1)
    rr = static_residual(xr, ClampTangents(end=-t0), 3)  # reversed: the tangent at the end points back along −x
    assert rr.shape == (N - 3,)
    assert float(rr.max()) < 0.05
    wrong = static_residual(xr, ClampTangents(end=-unit(1.0, ty + 0.02, tz)), 3)
    assert float(wrong[-1]) > 1000.0


def test_incremental_and_rollout_forms_see_a_turning_clamp():
    """Quasi-static: the clamp turns 3 mrad per step and the fiber follows its analytic shape (≈ 0); a prediction
    that leaves the shape where it was while the tool turns is charged at the clamp's neighbour."""
    dt = 1.0  # slow: inertia ρA·Δx/dt² ≈ 1e-3 ρAg
    thetas = [0.0, 0.003, 0.006, 0.009, 0.012]
    xs = [cantilever(t) for t in thetas]
    cl = [ClampTangents(start=unit(1.0, t)) for t in thetas]
    p = params(2)
    res = rod_residual_incremental(xs[1], xs[2], xs[3], xs[4], dt, p, clamps_now=cl[3], clamps_next=cl[4])
    assert float(res.transverse.norm(dim=-1).max() / Q) < 0.05
    frozen = rod_residual_incremental(xs[1], xs[2], xs[3], xs[3], dt, p, clamps_now=cl[3], clamps_next=cl[4])
    assert float(frozen.transverse.norm(dim=-1)[0, 0] / Q) > 100.0
    hist = torch.stack(xs[:2], dim=1)
    seq = ClampTangents(start=torch.cat([c.start for c in cl[2:]], 0).unsqueeze(0))  # (1, 3, 2) at t+1..t+3
    good = physics_loss_rollout(hist, torch.stack(xs[2:], 1), dt, p, clamps=seq)
    still = physics_loss_rollout(hist, torch.stack([xs[2]] * 3, 1), dt, p, clamps=seq)
    assert float(good) < 1e-2
    assert float(still) > 100 * max(float(good), 1e-6)
    with pytest.raises(ValueError):
        rod_residual_incremental(xs[1], xs[2], xs[3], xs[4], dt, p, clamps_now=None, clamps_next=cl[4])


def test_without_clamps_the_residual_is_the_old_one():
    """No clamp: rows 2..N−3, the same numbers as before the boundary terms (the standing-wave tests hold unchanged)."""
    x = cantilever(0.02)
    r = static_residual(x, None, 2)
    assert r.shape == (N - 4,)
    assert residual_rows(N, None) == (2, N - 3)
    assert math.isfinite(float(r.sum()))


def test_a_clamp_allowance_of_its_own():
    """``clamp_tolerance_rho_a_g`` widens the dead zone at the clamp's neighbour only."""
    dt = 1.0
    thetas = [0.0, 0.003, 0.006, 0.009]
    xs = [cantilever(t) for t in thetas]
    cl = [ClampTangents(start=unit(1.0, t)) for t in thetas]
    frozen = dict(clamps_now=cl[2], clamps_next=cl[3])
    base = rod_residual_incremental(xs[0], xs[1], xs[2], xs[2], dt, params(2), **frozen).transverse.norm(dim=-1)[0] / Q
    wide = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, gravity_m_s2=(0.0, -G_M_S2),
                     clamp_tolerance_rho_a_g=float(base[0]) + 1.0)
    r = rod_residual_incremental(xs[0], xs[1], xs[2], xs[2], dt, wide, **frozen).transverse.norm(dim=-1)[0] / Q
    assert float(base[0]) > 100.0 and float(r[0]) == 0.0
    assert torch.allclose(r[1:], base[1:])


class _Recording:
    def __init__(self, meta, trajectories):
        self.meta, self.trajectories = meta, trajectories


def test_tool_frame_tangents_follow_a_turning_tool():
    """A straight fiber held by a tool that yaws: its tangent in the tool frame is recovered from the keypoints alone,
    and the table-frame tangents from the poses are the fiber's; a fixed end gets its constant tangent."""
    meta = DatasetMeta(N=N, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), control_layout=({"node": N - 1, "inputs": [0, 1, 2],
                       "kind": "planar_twist"},), control_names=("vx", "vy", "wz"))
    c_true = np.array([np.cos(0.4), np.sin(0.4), 0.0])  # the fiber leaves the tool 0.4 rad off its x axis
    yaw = np.linspace(0.0, 0.5, 20)
    R = Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0]))
    t_end = R.apply(c_true)  # the fiber's tangent at the tool, table frame
    s = np.linspace(0.0, L, N)
    kp = np.stack([np.outer(s - L, t[:2]) for t in t_end])  # straight fibers ending at the origin along t_end
    pose = np.concatenate([np.zeros((20, 1, 3)), R.as_quat()[:, None]], axis=-1)
    tr = Trajectory(keypoints_m=kp, keypoints_true_m=kp, controls=np.zeros((20, 3)), gripper_pose=pose)
    ds = _Recording(meta, {"a": tr})
    c = tool_frame_tangents(ds, ["a"])
    assert np.allclose(c[1], c_true, atol=1e-9)
    assert np.allclose(c[0][:2], t_end[:, :2].mean(0) / np.linalg.norm(t_end[:, :2].mean(0)), atol=1e-9)  # fixed end
    tang = clamp_tangents(meta, c, pose[None])
    assert np.allclose(tang.end[0].numpy(), t_end[:, :2], atol=1e-9)
    assert tang.start.shape == (1, 20, 2)
