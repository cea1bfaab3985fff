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

Irregular spacing and two driven ends (real recordings, `coiler import`): with ``rest_lengths_m`` h_j (segment j
between nodes j and j+1, measured from the data) the operators are the non-uniform ones —
D2(y)_i = ((y_{i+1} − y_i)/h_i − (y_i − y_{i−1})/h_{i−1}) / ℓ_i with ℓ_i = (h_{i−1} + h_i)/2, r_ssss = D2(D2(x)) on
nodes 2..N−3, and (T r_s)_s at node i = (T_i·Δx_i/h_i − T_{i−1}·Δx_{i−1}/h_{i−1}) / ℓ_i — which reduce exactly to
the equal-spacing formulas above when every h_j is the same (without rest lengths the old, equal-spacing code runs,
so planar training is unchanged). ``gravity_m_s2`` (3D recordings, z up: (0, 0, −g)) adds the weight −ρA·g to the
absolute balance; it is constant, so it cancels in the incremental and rollout forms. Driven nodes (any number, at
either end or inside) carry no residual row: rows 0, 1, N−2, N−1 are outside the stencil, and an interior driven
node gets weight 0 (`coiler.predictor.train.transverse_node_weight`).

Clamps (`ClampTangents`, config ``training.physics.clamp_tangents``; the two-arm config sets it): a gripper fixes its
end's position *and* tangent, so each clamped end's tangent (the recorded tool orientation times the fiber's direction
in the tool frame, `coiler.predictor.clamps`) is a boundary condition. A ghost node beyond the clamp (the quartic
through x₀..x₃ with that slope) closes the 4th difference at the clamp's neighbour, whose row (node 1 / N−2) then joins
the residual with the tension on the end segment; a rotating tool now bends the fiber next to it in the prior too.
Tested on clamped small-deflection cantilevers with a rotated clamp (tests/test_clamp_residual.py): the analytic
shape's residual vanishes there, a wrong tangent δ costs 4·EI·δ/h³ (≈ 425 ρAg per rad for the 0.6 m fiber).
Twist about the tangent is not carried: this residual is the centreline (Kirchhoff rod without a material frame),
where a uniform twist τ enters only as GJ·τ·(r_s × r_sss), about 0.72·τ·h of the bending term per node (≤ 5 % at the
MPC's 0.8 rad between the tools over 0.6 m, h = 5 cm); carrying it needs a material frame the keypoints do not give.
Gravity: in the absolute form the weight −ρA·g (``gravity_m_s2``); it is constant and cancels in the incremental and
rollout forms (where the fiber lies on the table the table carries it; the planar cell's data are in the table plane).
Measured on the two-arm rig's true motion (`python -m coiler.predictor.residual_probe`, docs/predictors.md): the
clamp's rows carry more model error than the inner ones, so they have their own allowance
(``clamp_tolerance_rho_a_g``). Parameters never default: a fiber marked
``"physical": "unknown"`` (or lacking EI/ρA and E/ρ/diameter) is refused by `RodParams.from_fiber`.

Three forms (config ``training.physics.residual``):
- ``absolute`` (`rod_residual`): the balance at t+1, as the paper writes it.
- ``incremental`` (`rod_residual_incremental`): its change from t to t+1.
- ``rollout`` (`physics_loss_rollout`, the default): the incremental residual along a predicted rollout
  x̂(t+1..t+R) under the recorded controls, at steps t+2..t+R only, so that every spatial difference is taken
  between *predicted* states.
Why the rollout form (measured on the rig's camera data, `coiler/models/MODELS.md`): the perceived x(t) carries
~0.3 mm of perception error and the 4th difference amplifies it (≈ 8.4·σ/h⁴·EI ≈ 5–9 ρAg per node at h = 5 cm).
Any residual that differences the *observed* x(t) against the prediction therefore scores the true next state
badly — mean ‖R/ρAg‖² (transverse + axial) of the true next states against the perceived history is 15.7 in the
incremental form (72 with truth + 0.5 mm Gaussian noise) but 0.78 in the rollout form, the same as against the true
history (0.78; incremental 0.79) — and rewards predictions that copy the input's noise. The
incremental form's "noise cancels" holds only for such a copying prediction (an earlier claim here said it
cancels exactly; that was wrong for the prediction we want).
Consistency with the rig (rollout form, true keypoints, nominal EI, μ): mean ‖R/ρAg‖² 0.1–0.4 at the inner
nodes, rising to 1.4–2.0 at the two nodes next to the gripper (not explained by internal damping: a Kelvin–Voigt
term made it worse; the end is not lifted off the table); strain change 0.0016 (ε_ref units): the rig is
inextensible at marker resolution. ``tolerance_rho_a_g`` (default config 3 ρAg) widens the dead zone by that
measured model error (the true rollouts then score 0.022), so the transverse term charges gross violations (kinks, the 7–13 of an unconstrained
network's rollouts) rather than the prior's own error.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from coiler.core.constants import G_M_S2
from coiler.core.rod_material import rod_material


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
    transverse_weight: float = 1.0
    tolerance_rho_a_g: float = 0.0  # extra dead-zone radius of the transverse residual (model-error allowance), × ρAg
    clamp_tolerance_rho_a_g: float | None = None  # the same at a clamp's neighbour (None: tolerance_rho_a_g), × ρAg
    rest_lengths_m: tuple[float, ...] = ()  # (N−1,) segment rest lengths; () = equal spacing (observed mean)
    gravity_m_s2: tuple[float, ...] = ()  # (d,) gravity vector in the data frame; () = none in the plane (table)

    @staticmethod
    def from_fiber(fiber: dict, where: str = "fiber", **overrides) -> RodParams:
        """From a dataset's fiber dict: either EI / ρA directly or FiberConfig fields (E, ρ, diameter).

        Refuses (one-line `DataError`) a fiber whose parameters are unknown or incomplete: the residual never
        falls back to some other fiber's values.
        """
        m = rod_material(fiber, where=where)  # the one fiber → rod mapping; μ 0 where the record gives none
        kw = dict(bending_stiffness_nm2=m.bending_stiffness_nm2, mass_per_length_kg_m=m.mass_per_length_kg_m,
                  friction=0.0 if m.friction is None else m.friction)
        kw.update(overrides)
        return RodParams(**kw)


@dataclass
class Residual:
    """transverse: (B, n, d) N/m on nodes lo..hi (2..N−3, or 1..N−2 with both ends clamped); strain_change: (B, N−1);
    tension: (B, n + 1) N on segments lo−1..hi."""

    transverse: Tensor
    strain_change: Tensor
    tension: Tensor


@dataclass
class ClampTangents:
    """The fiber's unit tangent at a clamped end (the direction of increasing node index), one (B, d) tensor per end,
    at the time of the state it goes with; None = that end is not clamped (a free end or one whose orientation is
    unknown: its two outer rows stay out of the residual).

    Why: a clamp prescribes the end's position *and* its tangent (the tool's orientation). With the tangent known, a
    ghost node beyond the clamp closes the 4th-difference stencil at the clamp's neighbour, so that node's balance
    enters the residual and a rotated clamp bends the fiber there. The ghost is the value at −h of the quartic through
    x₀, x₁, x₂, x₃ with slope t₀ at the clamp: x₋₁ = −10/3·x₀ + 6x₁ − 2x₂ + 1/3·x₃ − 4h·t₀ (mirrored at the other end).
    The quartic is the exact small-deflection shape of a uniformly loaded beam, so the residual of an exact static
    solution is zero at the clamp's neighbour too; the mirror ghost x₁ − 2h·t₀ (central slope) is not: its error
    EI·w‴(0)/3h is ≈ 4 ρAg for a 13-marker cantilever under its own weight.
    """

    start: Tensor | None = None
    end: Tensor | None = None

    def at(self, k: int) -> ClampTangents:
        """Step k of sequences (B, S, d) of tangents."""
        return ClampTangents(None if self.start is None else self.start[:, k], None if self.end is None else self.end[:, k])


def residual_rows(N: int, clamps: ClampTangents | None) -> tuple[int, int]:
    """(lo, hi): the nodes whose force balance the residual carries — 2..N−3, widened to 1 / N−2 at a clamped end."""
    lo = 1 if clamps is not None and clamps.start is not None else 2
    hi = N - 2 if clamps is not None and clamps.end is not None else N - 3
    return lo, hi


def _with_ghosts(x: Tensor, h: Tensor, clamps: ClampTangents | None) -> tuple[Tensor, Tensor]:
    """x (B, N, d) with a ghost node beyond each clamped end (`ClampTangents`: the quartic with the clamp's slope) and
    the matching spacing (per-segment spacings get the end segment's length mirrored; the ghost uses it as h)."""
    if clamps is None or (clamps.start is None and clamps.end is None):
        return x, h
    per_seg = h.shape[1] > 1
    parts, hs = [x], [h]
    if clamps.start is not None:
        h0 = (h[:, :1] if per_seg else h)[:, 0]
        ghost = -10.0 / 3.0 * x[:, 0] + 6.0 * x[:, 1] - 2.0 * x[:, 2] + x[:, 3] / 3.0 - 4.0 * h0 * clamps.start.to(x)
        parts.insert(0, ghost.unsqueeze(1))
        if per_seg:
            hs.insert(0, h[:, :1])
    if clamps.end is not None:
        h1 = (h[:, -1:] if per_seg else h)[:, 0]
        ghost = -10.0 / 3.0 * x[:, -1] + 6.0 * x[:, -2] - 2.0 * x[:, -3] + x[:, -4] / 3.0 + 4.0 * h1 * clamps.end.to(x)
        parts.append(ghost.unsqueeze(1))
        if per_seg:
            hs.append(h[:, -1:])
    return torch.cat(parts, dim=1), (torch.cat(hs, dim=1) if per_seg else h)


def _seg_len(x: Tensor) -> Tensor:
    d = x[:, 1:] - x[:, :-1]
    return torch.sqrt((d * d).sum(-1) + 1e-18)


def _spacing(x_now: Tensor, p: RodParams) -> Tensor:
    """Arc-length steps: (1, N−1, 1) rest lengths if the data gives them, else (B, 1, 1) the observed mean spacing."""
    if p.rest_lengths_m:
        if len(p.rest_lengths_m) != x_now.shape[1] - 1:
            raise ValueError("rest_lengths_m needs N - 1 values")
        return torch.tensor(p.rest_lengths_m, dtype=x_now.dtype, device=x_now.device).view(1, -1, 1)
    return _seg_len(x_now).mean(dim=1).view(x_now.shape[0], 1, 1)


def _d2_nonuniform(y: Tensor, h: Tensor) -> Tensor:
    """Second arc-length derivative at nodes 1..n−2 of y (B, n, d) on segments h (·, n−1, 1): (B, n−2, d)."""
    slope = (y[:, 1:] - y[:, :-1]) / h
    return (slope[:, 1:] - slope[:, :-1]) / (0.5 * (h[:, 1:] + h[:, :-1]))


def _tension_matrix(xs: Tensor, h: Tensor, lo: int = 2, hi: int | None = None) -> Tensor:
    """A with (A T)_node = (T r_s)_s at nodes lo..hi (default 2..N−3), T on segments lo−1..hi: (B, n·d, n + 1).

    h: (B, 1, 1) equal spacing or (·, N−1, 1) per-segment rest lengths (non-uniform form, module docstring).
    """
    B, N, d = xs.shape
    hi = N - 3 if hi is None else hi
    n_nodes = hi - lo + 1
    n_t = n_nodes + 1
    A = torch.zeros(B, n_nodes, n_t, d, dtype=xs.dtype, device=xs.device)
    rows = torch.arange(n_nodes, device=xs.device)
    # node i = lo + r: (T r_s)_s = T_i·seg_i − T_{i−1}·seg_{i−1}; unknown index k = segment − (lo − 1)
    if h.shape[1] > 1:
        node_len = 0.5 * (h[:, 1:] + h[:, :-1])  # ℓ_i at nodes 1..N−2, (·, N−2, 1)
        tangent = (xs[:, 1:] - xs[:, :-1]) / h  # Δx_j / h_j, (B, N−1, d)
        ell = node_len[:, lo - 1:hi]  # nodes lo..hi
        A[:, rows, rows + 1] = tangent[:, lo:hi + 1] / ell
        A[:, rows, rows] = -tangent[:, lo - 1:hi] / ell
    else:
        seg = (xs[:, 1:] - xs[:, :-1]) / (h * h)  # Δx / h², (B, N-1, d)
        A[:, rows, rows + 1] = seg[:, lo:hi + 1]  # segment i   -> k = r + 1
        A[:, rows, rows] = -seg[:, lo - 1:hi]  # segment i-1 -> k = r
    return A.permute(0, 1, 3, 2).reshape(B, n_nodes * d, n_t)


def _eliminate_tension(b: Tensor, A: Tensor, reg_rel: float, solve: bool) -> tuple[Tensor, Tensor]:
    """z = b − A·T with T = argmin ‖b − A T‖² + reg·‖T‖² (or T = 0); b (B, n, d) → (z (B, n, d), T (B, N−3))."""
    B, n, d = b.shape
    n_t = A.shape[2]
    bb = b.reshape(B, n * d, 1)
    if solve:
        AtA = A.transpose(1, 2) @ A
        reg = reg_rel * (AtA.diagonal(dim1=1, dim2=2).mean(dim=1).view(B, 1, 1) + 1e-30)
        eye = torch.eye(n_t, dtype=b.dtype, device=b.device).unsqueeze(0)
        T = torch.linalg.solve(AtA + reg * eye, A.transpose(1, 2) @ bb)
    else:
        T = torch.zeros(B, n_t, 1, dtype=b.dtype, device=b.device)
    return (bb - A @ T).reshape(B, n, d), T[..., 0]


def _dead_zone(z: Tensor, radius: Tensor) -> Tensor:
    zn = torch.sqrt((z * z).sum(-1, keepdim=True) + 1e-30)
    return z * torch.clamp(1.0 - radius / zn, min=0.0)


def _d4(x: Tensor, h: Tensor) -> Tensor:
    """r_ssss at nodes 2..N−3: the equal-spacing stencil for h (B, 1, 1), D2(D2(x)) for per-segment h (·, N−1, 1)."""
    if h.shape[1] > 1:
        return _d2_nonuniform(_d2_nonuniform(x, h), h[:, 1:-1])
    return (x[:, :-4] - 4 * x[:, 1:-3] + 6 * x[:, 2:-2] - 4 * x[:, 3:-1] + x[:, 4:]) / h**4


def _friction(v: Tensor, p: RodParams) -> tuple[Tensor, Tensor]:
    """Kinetic friction force per length f_kin (B, n, d) and the stick radius (B, n, 1) at velocities v."""
    speed2 = (v * v).sum(-1, keepdim=True)
    w = p.mass_per_length_kg_m * G_M_S2 * p.friction
    f_kin = -w * v / torch.sqrt(speed2 + p.v_eps_m_s**2)
    stick = w * p.v_eps_m_s**2 / (speed2 + p.v_eps_m_s**2)
    return f_kin, stick


def rod_residual(x_prev: Tensor, x_now: Tensor, x_next: Tensor, dt_s: float, p: RodParams, solve_tension: bool = True,
                 clamps: ClampTangents | None = None) -> Residual:
    """Residual of the inextensible rod at t+1 from x(t−1), x(t), x̂(t+1), each (B, N, d) metres (N ≥ 5).

    ``solve_tension=False`` sets T ≡ 0: the plain Euler–Bernoulli beam (for tests and diagnostics). ``clamps``: the
    tangents at t+1 of the clamped ends (`ClampTangents`): their neighbours' rows join the residual.
    """
    B, N, d = x_next.shape
    if N < 5:
        raise ValueError("the rod residual needs N >= 5 keypoints")
    h = _spacing(x_now, p)  # arc-length steps: the data's rest lengths, else the observed mean spacing
    lo, hi = residual_rows(N, clamps)
    r_t = (x_next - x_now) / dt_s
    r_tt = (x_next - 2.0 * x_now + x_prev) / (dt_s * dt_s)
    core = slice(lo, hi + 1)
    x_ext, h_ext = _with_ghosts(x_next, h, clamps)
    F = p.mass_per_length_kg_m * r_tt[:, core] + p.bending_stiffness_nm2 * _d4(x_ext, h_ext) + p.damping_n_s_m2 * r_t[:, core]
    if p.gravity_m_s2:  # ρA r_tt = … + ρA g  →  the weight moves to the left-hand side
        F = F - p.mass_per_length_kg_m * torch.tensor(p.gravity_m_s2, dtype=F.dtype, device=F.device).view(1, 1, d)
    f_kin, stick = _friction(r_t[:, core], p)
    z, T = _eliminate_tension(F - f_kin, _tension_matrix(x_next, h, lo, hi), p.tension_reg, solve_tension)
    l_now = _seg_len(x_now)
    strain = (_seg_len(x_next) - l_now) / l_now
    return Residual(transverse=_dead_zone(z, stick), strain_change=strain, tension=T)


def rod_residual_incremental(x_tm2: Tensor, x_tm1: Tensor, x_now: Tensor, x_next: Tensor, dt_s: float, p: RodParams,
                             solve_tension: bool = True, clamps_now: ClampTangents | None = None,
                             clamps_next: ClampTangents | None = None) -> Residual:
    """The change of the rod's force balance from t to t+1 (needs history m >= 2): noise-robust form.

    With F(τ) = ρA r_tt + EI r_ssss + c r_t evaluated at τ = t (observed x(t−2..t)) and τ = t+1 (x(t−1), x(t),
    x̂(t+1)), the balance F(τ) = (T r_s)_s + f(τ) at both times gives
        F(t+1) − F(t) − (ΔT r_s)_s − f_kin(t+1) = −f(t)  with |f(t)| ≤ μρAg (Coulomb, direction unknown),
    so the residual is z = F(t+1) − F(t) − f_kin(t+1) − (ΔT r_s)_s in a dead zone of radius μρAg + the stick
    radius at t+1; ΔT is eliminated by least squares on the t+1 tangents. Why: EI r_ssss is linear in x, so
    the perception noise of x(t) cancels exactly in EI·Δr_ssss = EI·D4(x̂(t+1) − x(t)) — the absolute form
    instead charges the network for the noise it cannot remove (~9 ρAg per node, see the module docstring).
    Exact solutions of the PDE give zero in both forms; the incremental one constrains only changes.
    ``clamps_now`` / ``clamps_next``: the clamped ends' tangents at t and t+1 (both or neither), whose ghost nodes
    close the stencil at the clamps' neighbours (`ClampTangents`).
    """
    B, N, d = x_next.shape
    if N < 5:
        raise ValueError("the rod residual needs N >= 5 keypoints")
    if (clamps_now is None) != (clamps_next is None):
        raise ValueError("the incremental residual needs the clamp tangents at both t and t+1")
    h = _spacing(x_now, p)
    lo, hi = residual_rows(N, clamps_next)
    if (lo, hi) != residual_rows(N, clamps_now):
        raise ValueError("the same ends must be clamped at t and t+1")
    core = slice(lo, hi + 1)
    rho_a, ei, c = p.mass_per_length_kg_m, p.bending_stiffness_nm2, p.damping_n_s_m2
    v1 = (x_next - x_now) / dt_s
    v0 = (x_now - x_tm1) / dt_s
    a1 = (x_next - 2.0 * x_now + x_tm1) / (dt_s * dt_s)
    a0 = (x_now - 2.0 * x_tm1 + x_tm2) / (dt_s * dt_s)
    x1_ext, h_ext = _with_ghosts(x_next, h, clamps_next)
    x0_ext, _ = _with_ghosts(x_now, h, clamps_now)
    dF = rho_a * (a1 - a0)[:, core] + ei * _d4(x1_ext - x0_ext, h_ext) + c * (v1 - v0)[:, core]
    f_kin, stick = _friction(v1[:, core], p)
    z, T = _eliminate_tension(dF - f_kin, _tension_matrix(x_next, h, lo, hi), p.tension_reg, solve_tension)
    radius = stick + rho_a * G_M_S2 * (p.friction + p.tolerance_rho_a_g)
    if p.clamp_tolerance_rho_a_g is not None and clamps_next is not None:  # the clamps' neighbours: their own allowance
        extra = torch.zeros(1, hi - lo + 1, 1, dtype=radius.dtype, device=radius.device)
        if clamps_next.start is not None:
            extra[:, 0] = p.clamp_tolerance_rho_a_g - p.tolerance_rho_a_g
        if clamps_next.end is not None:
            extra[:, -1] = p.clamp_tolerance_rho_a_g - p.tolerance_rho_a_g
        radius = radius + rho_a * G_M_S2 * extra
    l_now = _seg_len(x_now)
    strain = (_seg_len(x_next) - l_now) / l_now
    return Residual(transverse=_dead_zone(z, radius), strain_change=strain, tension=T)


def physics_loss_rollout(history: Tensor, predicted: Tensor, dt_s: float, p: RodParams, node_weight: Tensor | None = None,
                         clamps: ClampTangents | None = None) -> Tensor:
    """Loss_p over a predicted trajectory: the incremental residual at every predicted step t+k, k >= 2.

    history: (B, k0, N, d) observed states ending at x(t) (k0 >= 2); predicted: (B, R, N, d) the model's rollout
    x̂(t+1..t+R) under the recorded controls (R >= 2). Why (measured on the rig data, coiler/models/MODELS.md): any
    residual whose spatial differences touch the *observed* x(t) sees its perception noise — the true x(t+1) scores
    ~72 against the noisy x(t) but 0.8 against the true x(t) — so it rewards predictions that copy the input's
    noise. From k = 2 on, the 4th difference EI·D4(x̂(t+k) − x̂(t+k−1)), the tension tangents and the strain change
    involve predicted states only; observed states enter only through ρA·r_tt (≈ 0.01 ρAg of noise). The residual
    is the same incremental rod balance, so exact solutions still give zero.
    clamps: tangent sequences (B, R, d) of the clamped ends at t+1..t+R (the recorded tool orientations,
    `ClampTangents`); node_weight: one weight per residual row (`residual_rows`).
    """
    if predicted.shape[1] < 2:
        raise ValueError("the rollout residual needs >= 2 predicted states")
    seq = torch.cat([history[:, -2:], predicted], dim=1)  # x(t-1), x(t), x̂(t+1), ...
    scale = p.mass_per_length_kg_m * G_M_S2
    total = seq.new_zeros(())
    count = 0
    for k in range(3, seq.shape[1]):  # x_next = x̂(t+k-1+...) with x_now = seq[k-1] predicted
        c_now = None if clamps is None else clamps.at(k - 3)  # predicted[k - 3] = seq[k - 1]
        c_next = None if clamps is None else clamps.at(k - 2)
        res = rod_residual_incremental(seq[:, k - 3], seq[:, k - 2], seq[:, k - 1], seq[:, k], dt_s, p,
                                       clamps_now=c_now, clamps_next=c_next)
        tr = ((res.transverse / scale) ** 2).sum(-1)  # (B, rows)
        tr = tr.mean() if node_weight is None else (tr * node_weight).sum(-1).mean() / node_weight.sum().clamp(min=1e-12)
        total = total + p.transverse_weight * tr + p.axial_weight * ((res.strain_change / p.strain_ref) ** 2).mean()
        count += 1
    return total / count


def physics_loss(history: Tensor, x_next: Tensor, dt_s: float, p: RodParams, form: str = "absolute") -> Tensor:
    """Loss_p (eq 12, dimensionless): mean ‖R/(ρA g)‖² + w_axial · mean((Δε/ε_ref)²).

    history: (B, k, N, d) observed states ending at x(t) (k >= 2; >= 3 for ``form='incremental'``);
    x_next: (B, N, d) the prediction x̂(t+1); form: 'absolute' (`rod_residual`) or 'incremental'
    (`rod_residual_incremental`).
    """
    if form == "incremental":
        if history.shape[1] < 3:
            raise ValueError("the incremental residual needs a history of >= 3 states (m >= 2)")
        res = rod_residual_incremental(history[:, -3], history[:, -2], history[:, -1], x_next, dt_s, p)
    elif form == "absolute":
        res = rod_residual(history[:, -2], history[:, -1], x_next, dt_s, p)
    else:
        raise ValueError(f"unknown residual form '{form}' (absolute or incremental)")
    scale = p.mass_per_length_kg_m * G_M_S2
    transverse = ((res.transverse / scale) ** 2).sum(-1).mean()
    axial = ((res.strain_change / p.strain_ref) ** 2).mean()
    return transverse + p.axial_weight * axial


def balance_weights(grad_d_norm: float, grad_p_norm: float, eps: float = 1e-8, share: float = 0.5) -> tuple[float, float]:
    """α, β of eq 14: α = ‖∇L_p‖/(‖∇L_d‖+‖∇L_p‖+ε), β = ‖∇L_d‖/(same); Loss = α·L_d + β·L_p (eq 13).

    With these the weighted gradients α∇L_d and β∇L_p are equally long, whatever the losses' sizes: a physics term that
    is nearly satisfied (zero inside its dead zone for most samples) still steers half of every step. ``share`` < 0.5
    scales β by share/(1 − share), so β‖∇L_p‖ / (α‖∇L_d‖ + β‖∇L_p‖) = share (0.5 = the paper).
    """
    if not 0.0 < share <= 0.5:
        raise ValueError(f"physics share must be in (0, 0.5], got {share}")
    total = grad_d_norm + grad_p_norm + eps
    return grad_p_norm / total, grad_d_norm / total * (share / (1.0 - share))


def set_balanced_gradients(loss_d: Tensor, loss_p: Tensor, params: list, eps: float = 1e-8, share: float = 0.5) -> tuple[float, float]:
    """Write α∇L_d + β∇L_p (eqs 13–15, `balance_weights`) into ``params``' ``.grad``; returns (α, β)."""
    g_d = torch.autograd.grad(loss_d, params, retain_graph=True, allow_unused=True)
    g_p = torch.autograd.grad(loss_p, params, allow_unused=True)
    g_d = [torch.zeros_like(p) if g is None else g for g, p in zip(g_d, params)]
    g_p = [torch.zeros_like(p) if g is None else g for g, p in zip(g_p, params)]
    nd = float(torch.sqrt(sum((g * g).sum() for g in g_d)))
    npn = float(torch.sqrt(sum((g * g).sum() for g in g_p)))
    alpha, beta = balance_weights(nd, npn, eps, share)
    for p, gd, gp in zip(params, g_d, g_p):
        p.grad = alpha * gd + beta * gp
    return alpha, beta
