"""The rod residual for irregular marker spacing, gravity and two driven ends, against analytic references:
the equal-spacing formula (same numbers), a straight chain at rest, a discrete hanging chain in equilibrium, a
straight horizontal chain under gravity (what no tension can hold), and the non-uniform 4th derivative."""

import math

import numpy as np
import pytest
import torch

from coiler.core.errors import DataError
from coiler.predictor.physics_loss import RodParams, _d4, rod_residual, rod_residual_incremental

G = 9.80665
RHO_A = 0.25


def _params(**kw) -> RodParams:
    base = dict(bending_stiffness_nm2=5e-5, mass_per_length_kg_m=RHO_A, tension_reg=1e-12)
    base.update(kw)
    return RodParams(**base)


def test_uniform_rest_lengths_give_the_equal_spacing_formula():
    gen = torch.Generator().manual_seed(0)
    x0 = torch.linspace(0, 1, 13, dtype=torch.float64).view(1, 13, 1) * torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    xs = [x0 + 0.01 * torch.randn(4, 13, 3, generator=gen, dtype=torch.float64) for _ in range(4)]
    h = float(torch.linalg.norm(xs[2][:, 1:] - xs[2][:, :-1], dim=-1).mean())
    # one sample per batch so that the observed mean spacing is the single h of the rest lengths
    for b in range(4):
        s = [x[b:b + 1] for x in xs]
        hb = float(torch.linalg.norm(s[2][:, 1:] - s[2][:, :-1], dim=-1).mean())
        old, new = _params(friction=0.3), _params(friction=0.3, rest_lengths_m=(hb,) * 12)
        a, b_ = rod_residual(s[1], s[2], s[3], 0.1, old), rod_residual(s[1], s[2], s[3], 0.1, new)
        torch.testing.assert_close(b_.transverse, a.transverse, rtol=1e-9, atol=1e-9)
        torch.testing.assert_close(b_.tension, a.tension, rtol=1e-7, atol=1e-9)
        a, b_ = rod_residual_incremental(*s, 0.1, old), rod_residual_incremental(*s, 0.1, new)
        torch.testing.assert_close(b_.transverse, a.transverse, rtol=1e-9, atol=1e-9)
    assert h > 0


def test_straight_chain_at_rest_has_no_residual():
    rest = (0.02, 0.1, 0.09, 0.11, 0.1, 0.08, 0.12, 0.1, 0.02)
    s = np.concatenate([[0.0], np.cumsum(rest)])
    direction = np.array([0.6, 0.0, 0.8])
    x = torch.as_tensor(s[:, None] * direction, dtype=torch.float64).unsqueeze(0)
    res = rod_residual(x, x, x, 0.1, _params(rest_lengths_m=rest))
    assert float(res.transverse.abs().max()) < 1e-9 and float(res.strain_change.abs().max()) < 1e-12


def _hanging_chain(rest: tuple[float, ...], H: float = 1.0, V0: float = -1.0) -> torch.Tensor:
    """A discrete chain of nodal weights ρA·ℓ_i·g in equilibrium: segment tension vectors τ_i = τ_{i−1} + ρA g ℓ_i ẑ."""
    h = np.asarray(rest)
    ell = 0.5 * (h[1:] + h[:-1])  # nodes 1..N−2
    tau = [np.array([H, 0.0, V0])]
    for li in ell:
        tau.append(tau[-1] + np.array([0.0, 0.0, RHO_A * G * li]))
    x = [np.zeros(3)]
    for hi, t in zip(h, tau):
        x.append(x[-1] + hi * t / np.linalg.norm(t))
    return torch.as_tensor(np.stack(x), dtype=torch.float64).unsqueeze(0)


def test_hanging_chain_in_equilibrium_has_no_residual_with_gravity():
    rest = (0.021, 0.107, 0.102, 0.099, 0.097, 0.101, 0.102, 0.103, 0.107, 0.098, 0.078, 0.024)
    x = _hanging_chain(rest)
    p = _params(bending_stiffness_nm2=0.0, rest_lengths_m=rest, gravity_m_s2=(0.0, 0.0, -G))
    res = rod_residual(x, x, x, 0.1, p)
    assert float(res.transverse.abs().max()) < 1e-6 * RHO_A * G
    # the solved tension is the chain's (T_j = |τ_j| on segments 1..N−3)
    assert float(res.tension[0, 0]) == pytest.approx(math.hypot(1.0, -1.0 + RHO_A * G * 0.5 * (rest[0] + rest[1])), rel=1e-6)
    # equal-spacing assumption on this irregular chain: a spurious residual
    bad = rod_residual(x, x, x, 0.1, _params(bending_stiffness_nm2=0.0, gravity_m_s2=(0.0, 0.0, -G)))
    assert float(bad.transverse.abs().max()) > 0.05 * RHO_A * G


def test_straight_horizontal_chain_under_gravity_leaves_its_weight():
    rest = (0.05, 0.1, 0.07, 0.1, 0.12, 0.1, 0.05)
    s = np.concatenate([[0.0], np.cumsum(rest)])
    x = torch.as_tensor(np.stack([s, 0 * s, 0 * s + 0.5], axis=1), dtype=torch.float64).unsqueeze(0)
    res = rod_residual(x, x, x, 0.1, _params(rest_lengths_m=rest, gravity_m_s2=(0.0, 0.0, -G)))
    want = torch.zeros_like(res.transverse)
    want[..., 2] = RHO_A * G  # tension acts along x only: the weight stays unexplained
    torch.testing.assert_close(res.transverse, want, rtol=1e-6, atol=1e-8)


def test_nonuniform_fourth_derivative():
    rng = np.random.default_rng(0)
    h = torch.as_tensor(rng.uniform(0.02, 0.12, 12), dtype=torch.float64).view(1, 12, 1)
    s = torch.cat([torch.zeros(1, 1, 1, dtype=torch.float64), torch.cumsum(h, dim=1)], dim=1)
    quad = torch.cat([s, 3 * s**2 - s, 0 * s], dim=-1)  # D4 of a quadratic is 0 on any grid
    assert float(_d4(quad, h).abs().max()) < 1e-8

    def err(n: int) -> float:  # y = sin(s) on a smoothly irregular grid: D4 → sin, the error falls with refinement
        u = torch.linspace(0, 1, n, dtype=torch.float64)
        sg = u + 0.05 * torch.sin(2 * math.pi * u)
        y = torch.sin(3 * sg).view(1, n, 1)
        hh = (sg[1:] - sg[:-1]).view(1, n - 1, 1)
        return float((_d4(y, hh)[0, :, 0] - 81 * torch.sin(3 * sg[2:-2])).abs().max())

    e1, e2 = err(41), err(81)
    assert e2 < e1 / 1.8 and e2 < 0.05 * 81


def test_from_fiber_never_defaults():
    with pytest.raises(DataError, match="unknown"):
        RodParams.from_fiber({"name": "dlo1", "physical": "unknown"})
    with pytest.raises(DataError, match="needs"):
        RodParams.from_fiber({"name": "x", "diameter_m": 0.001})
    p = RodParams.from_fiber({"bending_stiffness_nm2": 5e-5, "mass_per_length_kg_m": 0.25})
    assert (p.bending_stiffness_nm2, p.mass_per_length_kg_m) == (5e-5, 0.25)
