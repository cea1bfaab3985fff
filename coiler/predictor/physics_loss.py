"""Physics-informed loss (paper §4.2–4.3, eqs 10, 12–15), made dimensionally sound for a fiber on a table.

The paper's PDE (eq 10), ρA·u_tt = EA·u_xx − EI·u_xxxx + D·R, is written for a displacement u. Applied
to centreline *positions* r(s, t) ∈ R^d, the axial term EA·r_ss is ill-posed: the fiber is practically
inextensible (EA ≈ 2 kN against mN loads), so its axial force is not EA times a measurable strain but a
reaction. We therefore use the inextensible Euler–Bernoulli rod (Kirchhoff rod in the plane / small
twist in 3D):

    ρA·r_tt = −EI·r_ssss + (T·r_s)_s − c·r_t + f_friction,     |r_s| = 1,

where the tension T(s, t) [N] is the Lagrange multiplier of inextensibility (the EA·u_xx term in the
limit EA → ∞, ε → 0 with EA·ε = T finite). T is not predicted: per sample it is eliminated by a small
regularised least-squares solve (T = argmin ‖R‖²), so the transverse residual measures what *no*
tension distribution can explain. Inextensibility itself becomes a separate axial residual, the
predicted change of segment strain. D·R(t) (the robot's action) enters as boundary conditions — the
clip and the gripper keypoints are prescribed, their rows carry no residual — plus the environment's
forces: viscous damping c·r_t (c = ``damping_n_s_m2``, 0 by default) and Coulomb table friction
μ·ρA·g. Friction is set-valued at rest (anything inside the disc of radius μρAg), so the residual is a
dead zone: z = F − f_kin(v) with F = ρA r_tt + EI r_ssss − (T r_s)_s + c r_t and
f_kin = −μρAg·v/√(|v|² + v_ε²); R = z·max(0, 1 − ρ/|z|) with the stick radius ρ = μρAg·v_ε²/(|v|² + v_ε²)
(ρ → μρAg at rest, → 0 quickly when sliding). With μ = 0 and c = 0 this is exactly the beam equation.

Discretisation (keypoints at equal arc length; h = mean keypoint spacing observed at time t):
- time, backward (implicit-Euler) form at t+1: r_t = (x̂(t+1) − x(t))/Δt,
  r_tt = (x̂(t+1) − 2x(t) + x(t−1))/Δt² (first order at t+1); all spatial terms at t+1, so the
  prediction must be a configuration the rod can actually be in — the same form a stable implicit
  integrator of this stiff, friction-dominated system uses.
- space: r_ssss_i = (x_{i−2} − 4x_{i−1} + 6x_i − 4x_{i+1} + x_{i+2})/h⁴ on nodes i = 2..N−3;
  (T r_s)_s at node i = (T_{i+½}·Δx_{i+½} − T_{i−½}·Δx_{i−½})/h² with T on segments 1..N−3.
- units: every term is a force per length (N/m); the residual is normalised by the weight per length
  ρA·g, the axial residual is the strain change divided by ``strain_ref`` (1 %, the keypoint-noise level).
Loss_p = mean(‖R/(ρAg)‖²) + w_axial·mean((Δε/ε_ref)²)  (eq 12 with the above residual).

Measured consistency of this prior (mean ‖R/(ρAg)‖² on consecutive *true* keypoints, nominal EI and μ,
`coiler.predictor.physics_loss.rod_residual`): the synthetic rod 0.02; the PyBullet rig 13–17 (0.04 only
if EI is scaled by 0.03, i.e. at marker resolution the rig's shapes are not friction-balanced nominal
elastica: its capsule chain, inflated inertia and creep differ). On perceived keypoints (0.5 mm noise)
the residual is ~70–85, dominated by the noise amplified by the 4th difference (≈ 8.4·σ/h⁴·EI ≈ 9 ρAg
per node at h = 5 cm): the physics term therefore mainly asks the network for a denoised, physically
consistent predicted shape. See coiler/models/MODELS.md for what it did to the errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

G_M_S2 = 9.81


@dataclass(frozen=True)
class RodParams:
    """Material/environment parameters of the residual (SI)."""

    bending_stiffness_nm2: float  # EI
    mass_per_length_kg_m: float  # ρA
    friction: float = 0.0  # μ (table)
    damping_n_s_m2: float = 0.0  # c, viscous damping per length
    v_eps_m_s: float = 2e-3  # Coulomb regularisation / stick threshold
    strain_ref: float = 0.01
    axial_weight: float = 1.0
    tension_reg: float = 1e-6  # Tikhonov weight of the tension solve (relative)

    @staticmethod
    def from_fiber(fiber: dict, **overrides) -> "RodParams":
        """From a dataset's fiber dict: either FiberConfig fields (E, ρ, diameter) or EI / ρA directly."""
        if "bending_stiffness_nm2" in fiber:
            ei, rho_a = float(fiber["bending_stiffness_nm2"]), float(fiber["mass_per_length_kg_m"])
        else:
            dia = float(fiber.get("diameter_m", 1e-3))
            ei = float(fiber.get("youngs_modulus_pa", 2.5e9)) * math.pi * dia**4 / 64.0
            rho_a = float(fiber.get("density_kg_m3", 1200.0)) * math.pi * dia**2 / 4.0
        kw = dict(bending_stiffness_nm2=ei, mass_per_length_kg_m=rho_a, friction=float(fiber.get("friction", 0.0)))
        kw.update(overrides)
        return RodParams(**kw)


@dataclass
class Residual:
    """transverse: (B, N−4, d) N/m on nodes 2..N−3; strain_change: (B, N−1); tension: (B, N−3) N."""

    transverse: Tensor
    strain_change: Tensor
    tension: Tensor


def _seg_len(x: Tensor) -> Tensor:
    d = x[:, 1:] - x[:, :-1]
    return torch.sqrt((d * d).sum(-1) + 1e-18)


def rod_residual(x_prev: Tensor, x_now: Tensor, x_next: Tensor, dt_s: float, p: RodParams, solve_tension: bool = True) -> Residual:
    """Residual of the inextensible rod at t+1 from x(t−1), x(t), x̂(t+1), each (B, N, d) metres (N ≥ 5).

    ``solve_tension=False`` sets T ≡ 0: the plain Euler–Bernoulli beam (for tests and diagnostics).
    """
    B, N, d = x_next.shape
    if N < 5:
        raise ValueError("the rod residual needs N >= 5 keypoints")
    h = _seg_len(x_now).mean(dim=1).view(B, 1, 1)  # arc-length step from the observed keypoints
    r_t = (x_next - x_now) / dt_s
    r_tt = (x_next - 2.0 * x_now + x_prev) / (dt_s * dt_s)
    xs = x_next
    d4 = (xs[:, :-4] - 4 * xs[:, 1:-3] + 6 * xs[:, 2:-2] - 4 * xs[:, 3:-1] + xs[:, 4:]) / h**4
    core = slice(2, N - 2)
    F = p.mass_per_length_kg_m * r_tt[:, core] + p.bending_stiffness_nm2 * d4 + p.damping_n_s_m2 * r_t[:, core]
    v = r_t[:, core]
    speed2 = (v * v).sum(-1, keepdim=True)
    w = p.mass_per_length_kg_m * G_M_S2 * p.friction
    root = torch.sqrt(speed2 + p.v_eps_m_s**2)
    f_kin = -w * v / root
    stick = w * p.v_eps_m_s**2 / (speed2 + p.v_eps_m_s**2)  # (B, N-4, 1)
    b = F - f_kin  # residual before tension, (B, N-4, d)
    # tension on segments 1..N-3 (segment j joins nodes j, j+1); node i uses segments i-1 (−) and i (+)
    seg = (xs[:, 1:] - xs[:, :-1]) / (h * h)  # Δx / h², (B, N-1, d)
    n_nodes, n_t = N - 4, N - 3
    A = torch.zeros(B, n_nodes, n_t, d, dtype=xs.dtype, device=xs.device)
    rows = torch.arange(n_nodes, device=xs.device)
    # node i = 2 + r: (T r_s)_s = T_i·seg_i − T_{i−1}·seg_{i−1}; unknown index k = segment − 1
    A[:, rows, rows + 1] = seg[:, 2:N - 2]  # segment i   -> k = i-1 = r+1
    A[:, rows, rows] = -seg[:, 1:N - 3]  # segment i-1 -> k = i-2 = r
    A = A.permute(0, 1, 3, 2).reshape(B, n_nodes * d, n_t)
    bb = b.reshape(B, n_nodes * d, 1)
    # R = b − A T (the term −(T r_s)_s moves the tension part to the left): minimise ‖b − A T‖²
    AtA = A.transpose(1, 2) @ A
    reg = p.tension_reg * (AtA.diagonal(dim1=1, dim2=2).mean(dim=1).view(B, 1, 1) + 1e-30)
    eye = torch.eye(n_t, dtype=xs.dtype, device=xs.device).unsqueeze(0)
    if solve_tension:
        T = torch.linalg.solve(AtA + reg * eye, A.transpose(1, 2) @ bb)  # (B, n_t, 1)
    else:
        T = torch.zeros(B, n_t, 1, dtype=xs.dtype, device=xs.device)
    z = (bb - A @ T).reshape(B, n_nodes, d)
    zn = torch.sqrt((z * z).sum(-1, keepdim=True) + 1e-30)
    R = z * torch.clamp(1.0 - stick / zn, min=0.0)
    l_now = _seg_len(x_now)
    strain = (_seg_len(x_next) - l_now) / l_now
    return Residual(transverse=R, strain_change=strain, tension=T[..., 0])


def physics_loss(x_prev: Tensor, x_now: Tensor, x_next: Tensor, dt_s: float, p: RodParams) -> Tensor:
    """Loss_p (eq 12, dimensionless): mean ‖R/(ρA g)‖² + w_axial · mean((Δε/ε_ref)²)."""
    res = rod_residual(x_prev, x_now, x_next, dt_s, p)
    scale = p.mass_per_length_kg_m * G_M_S2
    transverse = ((res.transverse / scale) ** 2).sum(-1).mean()
    axial = ((res.strain_change / p.strain_ref) ** 2).mean()
    return transverse + p.axial_weight * axial


def balance_weights(grad_d_norm: float, grad_p_norm: float, eps: float = 1e-8) -> tuple[float, float]:
    """α, β of eq 14: α = ‖∇L_p‖/(‖∇L_d‖+‖∇L_p‖+ε), β = ‖∇L_d‖/(same); Loss = α·L_d + β·L_p (eq 13)."""
    total = grad_d_norm + grad_p_norm + eps
    return grad_p_norm / total, grad_d_norm / total
