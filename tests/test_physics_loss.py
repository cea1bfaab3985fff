"""The rod residual against exact solutions: ≈ 0 on Euler–Bernoulli standing waves (ω² = EI k⁴/ρA), large
when perturbed; the tension multiplier recovers a known tension; friction's dead zone; eq 14 weights."""

import math

import pytest
import torch

from coiler.predictor.physics_loss import G_M_S2, RodParams, balance_weights, physics_loss, rod_residual, rod_residual_incremental

EI, RHO_A, L = 1.227e-4, 9.42e-4, 0.6  # the 1 mm, 2.5 GPa, 1.2 g/cm³ fiber
P = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A)
N, DT, T0_S = 61, 1e-5, 0.3


def omega(k, tension=0.0):
    return math.sqrt((EI * k**4 + tension * k**2) / RHO_A)


def states(modes, dt=DT, t=T0_S, n=N, steps=(-1, 0, 1)):
    """x(t+k·dt) for k in steps for r(s, t) = (s, Σ A sin(k s) cos(ω t)), as (1, n, 2) float64."""
    s = torch.linspace(0.0, L, n, dtype=torch.float64)
    out = []
    for tt in (t + k * dt for k in steps):
        y = sum(a * torch.sin(k * s) * math.cos(w * tt) for a, k, w in modes)
        out.append(torch.stack([s, y], -1).unsqueeze(0))
    return out


def rel(res, xs):
    inertia = RHO_A * (xs[2] - 2 * xs[1] + xs[0]) / DT**2
    return float(res.transverse.norm() / inertia[:, 2:-2].norm())


K1, K2 = 2 * math.pi / L, 3 * math.pi / L
EXACT = [(0.01, K1, omega(K1)), (0.004, K2, omega(K2))]


@pytest.mark.parametrize("solve_tension", [False, True])
def test_residual_vanishes_on_exact_standing_waves(solve_tension):
    xs = states(EXACT)
    assert rel(rod_residual(*xs, DT, P, solve_tension=solve_tension), xs) < 0.01


def test_beam_residual_is_large_for_wrong_frequency():
    xs = states([(0.01, K1, 1.3 * omega(K1)), (0.004, K2, omega(K2))])
    assert rel(rod_residual(*xs, DT, P, solve_tension=False), xs) > 0.3


def test_tension_multiplier_recovers_a_known_tension():
    # a tensioned beam: ρA w_tt = T0 w_ss − EI w_ssss, ω² = (EI k⁴ + T0 k²)/ρA. With T ≡ 0 the residual is
    # large; the least-squares tension makes it vanish and equals T0 (the inextensibility reaction).
    t0 = 0.02
    xs = states([(0.01, K1, omega(K1, t0)), (0.004, K2, omega(K2, t0))])
    assert rel(rod_residual(*xs, DT, P, solve_tension=False), xs) > 0.3
    res = rod_residual(*xs, DT, P, solve_tension=True)
    assert rel(res, xs) < 0.01
    assert float(res.tension.median()) == pytest.approx(t0, rel=0.02)


def test_residual_is_large_on_a_perturbed_prediction():
    xs = states(EXACT)
    bumped = xs[2].clone()
    bumped[0, N // 2, 1] += 1e-4  # a 0.1 mm kink in the predicted shape
    assert rel(rod_residual(xs[0], xs[1], bumped, DT, P), xs) > 1.0
    hist = torch.stack(xs[:2], dim=1)
    exact = physics_loss(hist, xs[2], DT, P)
    assert float(physics_loss(hist, bumped, DT, P)) > 100 * float(exact)


def test_friction_dead_zone_and_sliding():
    mu = 0.3
    p = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, friction=mu)
    weight = RHO_A * G_M_S2 * mu
    s = torch.linspace(0.0, L, N, dtype=torch.float64)
    bent = torch.stack([s, 1e-3 * torch.sin(K1 * s)], -1).unsqueeze(0)  # EI w_ssss ≈ 1.9e-4 N/m < μρAg ≈ 2.8e-3
    res = rod_residual(bent, bent, bent, 0.1, p, solve_tension=False)
    assert float(res.transverse.abs().max()) == 0.0  # static friction holds it
    # a straight rod sliding sideways at 5 cm/s with no force: the residual is the kinetic friction, μρAg
    straight = torch.stack([s, torch.zeros_like(s)], -1).unsqueeze(0)
    v = torch.tensor([0.0, 0.05], dtype=torch.float64)
    res = rod_residual(straight - 0.1 * v, straight, straight + 0.1 * v, 0.1, p, solve_tension=False)
    assert torch.allclose(res.transverse[..., 1], torch.full_like(res.transverse[..., 1], weight), rtol=0.01)


def test_axial_residual_counts_stretch():
    xs = states(EXACT)
    stretched = xs[2] * torch.tensor([1.01, 1.0], dtype=torch.float64)
    res = rod_residual(xs[0], xs[1], stretched, DT, P)
    assert float(res.strain_change.mean()) == pytest.approx(0.01, rel=0.05)


def test_balance_weights_eq14():
    a, b = balance_weights(3.0, 1.0)
    assert a == pytest.approx(0.25) and b == pytest.approx(0.75)
    a, b = balance_weights(0.0, 0.0)
    assert a == 0.0 and b == 0.0
    # the weighted gradients have equal norms: α‖g_d‖ = β‖g_p‖
    a, b = balance_weights(5.0, 0.2)
    assert a * 5.0 == pytest.approx(b * 0.2)


def test_balance_weights_physics_share():
    for gd, gp in ((5.0, 0.2), (0.3, 4.0)):
        for share in (0.1, 0.25, 0.5):
            a, b = balance_weights(gd, gp, share=share)
            assert b * gp / (a * gd + b * gp) == pytest.approx(share)
    with pytest.raises(ValueError):
        balance_weights(1.0, 1.0, share=0.6)


def test_incremental_residual_vanishes_on_exact_solutions_and_cancels_static_noise():
    xs = states(EXACT, steps=(-2, -1, 0, 1))
    inertia = RHO_A * (xs[3] - 2 * xs[2] + xs[1]) / DT**2
    res = rod_residual_incremental(*xs, DT, P)
    assert float(res.transverse.norm() / inertia[:, 2:-2].norm()) < 0.01
    # a fiber at rest with a static 0.5 mm measurement error, predicted to stay: the absolute residual charges the
    # noise (far beyond the friction budget), the incremental one sees no change of the force balance
    p = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, friction=0.3)
    s = torch.linspace(0.0, L, 13, dtype=torch.float64)
    shape = torch.stack([s, 0.05 * torch.sin(2 * s)], -1).unsqueeze(0)
    noisy = shape + 5e-4 * torch.randn(shape.shape, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    weight = RHO_A * G_M_S2
    assert float(rod_residual(noisy, noisy, noisy, 0.1, p).transverse.norm(dim=-1).max()) > 3 * weight
    assert float(rod_residual_incremental(noisy, noisy, noisy, noisy, 0.1, p).transverse.abs().max()) == 0.0
    # ... while a predicted kink (a change the rod cannot make) is charged
    kinked = noisy.clone()
    kinked[0, 6, 1] += 2e-3
    assert float(rod_residual_incremental(noisy, noisy, noisy, kinked, 0.1, p).transverse.norm(dim=-1).max()) > 3 * weight
    hist = torch.cat([noisy] * 3).unsqueeze(0)
    assert float(physics_loss(hist, kinked, 0.1, p, form="incremental")) > 10 * float(physics_loss(hist, noisy, 0.1, p, form="incremental")) + 1.0


def test_rollout_residual_ignores_the_observed_noise_and_keeps_the_physics():
    from coiler.predictor.physics_loss import physics_loss_rollout

    # exact solution over observed t-1, t and predicted t+1..t+3: ≈ 0 relative to a perturbed rollout
    xs = states(EXACT, steps=(-1, 0, 1, 2, 3))
    hist, pred = torch.cat(xs[:2]).unsqueeze(0), torch.cat(xs[2:]).unsqueeze(0)
    bumped = pred.clone()
    bumped[0, 2, 30, 1] += 1e-6
    assert float(physics_loss_rollout(hist, pred, DT, P)) < 1e-4 * float(physics_loss_rollout(hist, bumped, DT, P))
    # a fiber at rest observed with 0.5 mm noise; a perfect (denoised) prediction that it stays put. The one-step
    # incremental form charges the prediction for not copying the noise; the rollout form does not.
    p = RodParams(bending_stiffness_nm2=EI, mass_per_length_kg_m=RHO_A, friction=0.3)
    s = torch.linspace(0.0, L, 13, dtype=torch.float64)
    shape = torch.stack([s, 0.05 * torch.sin(2 * s)], -1).unsqueeze(0)
    noise = 5e-4 * torch.randn((1, 3, 13, 2), generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    observed = shape.unsqueeze(1) + noise
    perfect = torch.cat([shape] * 3).unsqueeze(0)
    assert float(physics_loss(observed, shape, 0.1, p, form="incremental")) > 10.0
    assert float(physics_loss_rollout(observed, perfect, 0.1, p)) < 0.05
    # ... and a kink the rod cannot make, predicted at t+2, is charged
    kinked = perfect.clone()
    kinked[0, 1:, 6, 1] += 2e-3
    assert float(physics_loss_rollout(observed, kinked, 0.1, p)) > 100 * float(physics_loss_rollout(observed, perfect, 0.1, p)) + 1.0
    with pytest.raises(ValueError, match=">= 2 predicted"):
        physics_loss_rollout(observed, perfect[:, :1], 0.1, p)
