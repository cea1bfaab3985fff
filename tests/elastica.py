"""Independent large-deflection references for a clamped-free inextensible elastic rod (Euler elastica), test-only.

Plane elastica, clamp at the origin with the tangent along +x, theta(s) the tangent angle, ' = d/ds:

- tip load P of constant direction -y at s = L (`tip_load_shooting`, `tip_load_elliptic`):
  EI theta' = -P (x(L) - x(s))  =>  theta'' = alpha cos(theta) on s in [0, 1] (s scaled by L), alpha = P L^2 / EI,
  theta(0) = 0, theta'(1) = 0.
- self-weight w = rho A g per length along -y (`self_weight_shooting`, `self_weight_bvp`):
  EI theta'' = w (L - s) cos(theta)  =>  theta'' = beta (1 - s) cos(theta), beta = w L^3 / EI, same boundary conditions.

Each load case is solved two independent ways (shooting on the tip angle from the free end with an adaptive ODE integrator
and a root finder; and closed-form elliptic integrals (Bisshopp & Drucker 1945) or scipy's collocation BVP solver), so the
references check each other; the tests also compare them with the classic published values.
Results are tip positions (x_tip, y_tip) in units of L (y negative = downwards / along the load).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_bvp, solve_ivp
from scipy.optimize import brentq
from scipy.special import ellipeinc, ellipkinc


def _from_tip(rhs_scale, theta_tip: float) -> tuple[float, float, float]:
    """Integrate theta'' = rhs_scale(s) cos(theta) backwards from the free end (theta(1) = theta_tip, theta'(1) = 0).

    Returns theta(0) and the tip position (x, y) relative to s = 0.
    """

    def f(s, u):
        th, k, x, y = u
        return [k, rhs_scale(s) * math.cos(th), math.cos(th), math.sin(th)]

    sol = solve_ivp(f, (1.0, 0.0), [theta_tip, 0.0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14)
    th0, _, x0, y0 = sol.y[:, -1]
    return th0, -x0, -y0


def _solve_shooting(rhs_scale) -> tuple[float, float, float]:
    """Shooting on the tip angle: find theta_tip in (-pi/2, 0] with theta(0) = 0 (the clamp).

    Integrating from the free end makes the one unknown the tip angle, and theta(0) is monotone in it on the stable
    branch (theta(0) > 0 for theta_tip = 0, < 0 for a vertical tip), so a bracketing root finder is safe for any load.
    """
    lo, hi = -0.5 * math.pi + 1e-9, 0.0
    if _from_tip(rhs_scale, hi)[0] == 0.0:
        return 1.0, 0.0, 0.0
    theta_tip = brentq(lambda t: _from_tip(rhs_scale, t)[0], lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
    _, x, y = _from_tip(rhs_scale, theta_tip)
    return x, y, theta_tip


def tip_load_shooting(alpha: float) -> tuple[float, float]:
    """Tip (x/L, y/L) of the cantilever under a constant-direction tip load, alpha = P L^2 / EI (shooting)."""
    x, y, _ = _solve_shooting(lambda s: alpha)
    return x, y


def tip_load_elliptic(alpha: float) -> tuple[float, float, float]:
    """Tip (x/L, y/L, tip angle rad) from the elliptic-integral solution (Bisshopp & Drucker 1945).

    With phi0 = |tip angle|, k^2 = (1 + sin phi0)/2 and sin(phi1) = 1/(sqrt(2) k):
    sqrt(alpha) = K(k) - F(phi1, k); x/L = sqrt(2 sin(phi0)/alpha); |y|/L = 1 - 2/sqrt(alpha) (E(k) - E(phi1, k)).
    phi0 is found by root finding on the first relation (scipy's incomplete integrals take m = k^2).
    """
    if alpha == 0.0:
        return 1.0, 0.0, 0.0

    def parts(phi0: float) -> tuple[float, float, float]:
        m = 0.5 * (1.0 + math.sin(phi0))
        phi1 = math.asin(min(1.0, 1.0 / math.sqrt(2.0 * m)))
        return m, phi1, ellipkinc(math.pi / 2, m) - ellipkinc(phi1, m)

    phi0 = brentq(lambda ph: parts(ph)[2] - math.sqrt(alpha), 1e-12, math.pi / 2 - 1e-12, xtol=1e-15, maxiter=200)
    m, phi1, _ = parts(phi0)
    x = math.sqrt(2.0 * math.sin(phi0) / alpha)
    y = -(1.0 - 2.0 / math.sqrt(alpha) * (ellipeinc(math.pi / 2, m) - ellipeinc(phi1, m)))
    return x, y, -phi0


def self_weight_shooting(beta: float) -> tuple[float, float]:
    """Tip (x/L, y/L) of the horizontally clamped cantilever sagging under its own weight, beta = w L^3 / EI (shooting)."""
    x, y, _ = _solve_shooting(lambda s: beta * (1.0 - s))
    return x, y


def self_weight_bvp(beta: float, nodes: int = 400) -> tuple[float, float]:
    """Tip (x/L, y/L) under self-weight from scipy's collocation BVP solver (independent of the shooting code).

    Unknowns theta, theta', x, y; BCs theta(0)=0, x(0)=0, y(0)=0, theta'(1)=0. Solved by continuation in beta
    from the linear solution, since the strongly sagging case needs a good initial guess.
    """
    s = np.linspace(0.0, 1.0, nodes)
    # linear beam guess for a small load
    b0 = min(beta, 1.0)
    th = -b0 * (s - s**2 + s**3 / 3.0) / 2.0
    u = np.vstack((th, np.gradient(th, s), np.cumsum(np.cos(th)) / nodes, np.cumsum(np.sin(th)) / nodes))
    for b in np.unique(np.concatenate((np.geomspace(b0, beta, 12) if beta > b0 else [], [beta]))):

        def f(s, u, b=b):
            return np.vstack((u[1], b * (1.0 - s) * np.cos(u[0]), np.cos(u[0]), np.sin(u[0])))

        def bc(ua, ub):
            return np.array([ua[0], ua[2], ua[3], ub[1]])

        sol = solve_bvp(f, bc, s, u, tol=1e-9, max_nodes=100000)
        if not sol.success:
            raise RuntimeError(f"self-weight elastica BVP failed at beta={b}: {sol.message}")
        u = sol.sol(s)
    return float(u[2, -1]), float(u[3, -1])
