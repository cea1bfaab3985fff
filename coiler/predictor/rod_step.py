"""A differentiable discrete-rod step over the N markers, with identifiable parameters θ (TorchScript-ready).

Why: the structured predictor (`coiler.predictor.structured`) adds a learned residual to a physical step, so the
network learns what the rod model misses instead of the whole dynamics. The step must be cheap (the MPC calls it
every tick), stable at the model's rate (10 Hz against stiff stretch and bending) and give the Jacobian w.r.t. the
control exactly. One **linearly implicit (backward) Euler step** (one Newton iteration of backward Euler, as in
Baraff & Witkin's cloth step) does all three: stable for any step size, one (N·d)² solve, and — the matrices being
taken at the current state — exactly affine in the control, so J comes out of the same solve.

Model, per unit mass per length ρA (so mass never needs to be known; θ are ratios to ρA):
- markers at the data's positions, lumped mass ℓ_i = half the adjacent rest lengths h (irregular spacing first-class);
- stretch: springs on the segments, energy ½·k_s·h_j·(l_j/h_j − 1)²; k_s = EA/ρA (m²/s²);
- bending: the quadratic (isometric) discrete bending energy ½·k_b·Σ ℓ_i |κ_i|², κ_i the non-uniform second
  difference of the positions; k_b = EI/ρA (m⁴/s²); linear in x, rotation invariant;
- gravity where the data has it (``gravity_m_s2``), viscous damping c (1/s, mass proportional);
- a surface (the planar table cell): regularised Coulomb friction −μ·g·v/√(|v|² + v_ε²), linearised implicitly;
- fixed markers stay still; driven markers follow their control (the linear velocity of their control group:
  a marker's own velocity, or the linear part of a gripper twist). The twist's rotation acts through the learned
  residual, and with ``clamped`` also on the held marker's neighbour: the fiber is clamped in the gripper, so that
  marker moves rigidly with it, v_nb = v_end + ω × (x_nb − x_end) at the current positions. That row depends on x(t)
  only, so the step stays affine in u and J exact.

Step (h = Δt, v = (x(t) − x(t−1))/Δt, K the stiffness matrix, D the damping + friction matrices, all at x(t), v;
α = ``implicitness``: 1 backward Euler (numerically dissipative, the most robust), ½ the implicit midpoint rule
(forces at the step's midpoint: no numerical damping of a linear rod)):
    (M + α·h·D + α²·h²·K)·Δv = h·(F(x) + f_damp(v) + f_fric(v) − α·h·K·v),
    x(t+1) = x(t) + Δt·(v + α·Δv),   with v + α·Δv = P·u on the constrained rows.
The constrained rows are replaced by identity rows, so one solve with 1 + n_u right-hand sides gives v(t+1) and
J = ∂v(t+1)/∂u. Double precision inside (stiff matrices), float32 out.

`identify` fits θ to recorded windows (rod alone, a short rollout under the recorded controls).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor, nn

# bounds of θ (per unit ρA): keep the implicit matrix well conditioned in double precision and the search finite
BOUNDS = {"bending_m4_s2": (1e-9, 1e3), "stretch_m2_s2": (1.0, 1e6), "damping_1_s": (1e-6, 1e5), "friction": (1e-6, 5.0)}
G_TABLE_M_S2 = 9.81  # the normal load of a fiber lying on a horizontal table (planar cell)


def bending_matrix(rest_m: np.ndarray) -> np.ndarray:
    """(N, N) LᵀWL of the discrete bending energy ½ Σ_i ℓ_i |κ_i|², κ = L x on the interior nodes (non-uniform)."""
    h = np.asarray(rest_m, float)
    N = len(h) + 1
    L = np.zeros((N - 2, N))
    w = np.zeros(N - 2)
    for r, i in enumerate(range(1, N - 1)):
        ell = 0.5 * (h[i - 1] + h[i])
        L[r, i - 1] = 1.0 / (h[i - 1] * ell)
        L[r, i] = -(1.0 / h[i - 1] + 1.0 / h[i]) / ell
        L[r, i + 1] = 1.0 / (h[i] * ell)
        w[r] = ell
    return L.T @ (w[:, None] * L)


def lumped_mass(rest_m: np.ndarray) -> np.ndarray:
    """(N,) length carried by each marker (m): half of each adjacent segment."""
    h = np.asarray(rest_m, float)
    return np.concatenate([[0.0], 0.5 * h]) + np.concatenate([0.5 * h, [0.0]])


class RodStep(nn.Module):
    """v(t+1) (B, N, d) m/s and J = ∂v/∂u (B, N·d, n_u) from history (B, ≥2, N, d) m and control (B, n_u).

    driven: per control group (driven node, the d input indices giving its linear velocity); fixed_nodes stay still.
    θ are stored as logs (``log_theta``: bending, stretch, damping, friction) so they stay positive while fitted.
    """

    def __init__(self, N: int, d: int, n_u: int, dt_s: float, rest_lengths_m: list[float], fixed_nodes: list[int],
                 driven: list[tuple[int, list[int]]], gravity_m_s2: list[float], surface: bool,
                 bending_m4_s2: float = 1e-3, stretch_m2_s2: float = 1e4, damping_1_s: float = 0.1,
                 friction: float = 0.3, v_eps_m_s: float = 5e-3, implicitness: float = 1.0,
                 clamped: list[tuple[int, int, list[int], list[int]]] | None = None):
        super().__init__()
        if len(rest_lengths_m) != N - 1:
            raise ValueError("rest_lengths_m needs N - 1 values")
        self.N, self.d, self.n_u, self.dt_s = N, d, n_u, float(dt_s)
        self.surface = bool(surface)
        self.v_eps_m_s = float(v_eps_m_s)
        if not 0.5 <= implicitness <= 1.0:
            raise ValueError("implicitness must be in [0.5, 1] (0.5: implicit midpoint, 1: backward Euler)")
        self.alpha = float(implicitness)
        self.g_normal = G_TABLE_M_S2
        Nd = N * d
        rest = np.asarray(rest_lengths_m, float)
        grav = list(gravity_m_s2) if gravity_m_s2 else [0.0] * d
        if len(grav) != d:
            raise ValueError("gravity_m_s2 needs d values (or none)")
        free = np.ones(Nd)
        P = np.zeros((Nd, n_u))
        for i in fixed_nodes:
            free[i * d:(i + 1) * d] = 0.0
        for node, inputs in driven:
            if len(inputs) != d:
                raise ValueError("a driven node needs d control inputs (its linear velocity)")
            free[node * d:(node + 1) * d] = 0.0
            for a, k in enumerate(inputs):
                P[node * d + a, int(k)] = 1.0
        # clamped: (neighbour, held node, its d linear inputs, its angular inputs: 1 in the plane (ωz), 3 in space);
        # v_nb = v_held + ω × r with r = x_nb − x_held: entries (row, input) = sign · r[comp] (−[r]× in space)
        rot_row, rot_col, rot_nb, rot_end, rot_comp, rot_sign = [], [], [], [], [], []
        cross = {2: [(0, 0, 1, -1.0), (1, 0, 0, 1.0)],  # (axis a, angular input c, component of r, sign): ωz × r
                 3: [(0, 1, 2, 1.0), (0, 2, 1, -1.0), (1, 0, 2, -1.0), (1, 2, 0, 1.0), (2, 0, 1, 1.0), (2, 1, 0, -1.0)]}
        for nb, end, lin, ang in clamped or []:
            if len(lin) != d or len(ang) != (1 if d == 2 else 3):
                raise ValueError("a clamped neighbour needs the held node's d linear and its angular inputs")
            free[nb * d:(nb + 1) * d] = 0.0
            for a, k in enumerate(lin):
                P[nb * d + a, int(k)] = 1.0
            for a, c, comp, sg in cross[d]:
                rot_row.append(nb * d + a)
                rot_col.append(int(ang[c]))
                rot_nb.append(nb)
                rot_end.append(end)
                rot_comp.append(comp)
                rot_sign.append(sg)
        self.n_rot = len(rot_row)
        mass = lumped_mass(rest)
        mflat = np.repeat(mass, d)
        # segment k's stiffness block H_k (d×d) lands in K at (k, k), (k+1, k+1) with +, (k, k+1), (k+1, k) with −:
        # K_flat = index_add(q_dst, vec(H)[q_src]·q_sign); per-node blocks go on the block diagonal at qn_dst
        src, dst, sign, ndst = [], [], [], []
        for k in range(N - 1):
            for a in range(d):
                for c in range(d):
                    for i, j, sg in ((k, k, 1.0), (k + 1, k + 1, 1.0), (k, k + 1, -1.0), (k + 1, k, -1.0)):
                        src.append((k * d + a) * d + c)
                        dst.append((i * d + a) * Nd + j * d + c)
                        sign.append(sg)
        for n in range(N):
            for a in range(d):
                for c in range(d):
                    ndst.append((n * d + a) * Nd + n * d + c)
        G = np.zeros((N - 1, N))  # segment force f_k acts + on node k, − on node k+1
        for k in range(N - 1):
            G[k, k], G[k, k + 1] = 1.0, -1.0
        f64 = torch.float64
        self.register_buffer("rest", torch.tensor(rest, dtype=f64))  # the only layout state a checkpoint must carry
        derived = {"mass": mass, "mflat": mflat, "mass_diag": np.diag(mflat), "bendK": np.kron(bending_matrix(rest), np.eye(d)),
                   "grav_force": (mass[:, None] * np.asarray(grav, float)[None, :]).reshape(-1), "free_dof": free, "P": P,
                   "free_outer": np.outer(free, free), "fixed_diag": np.diag(1.0 - free), "q_sign": np.asarray(sign),
                   "Gd": np.kron(G, np.eye(d)), "eye_d": np.eye(d)}
        for name, value in derived.items():  # derived from the layout and rest lengths: not stored in checkpoints
            self.register_buffer(name, torch.tensor(value, dtype=f64), persistent=False)
        rot_flat = [r * n_u + c for r, c in zip(rot_row, rot_col)]
        for name, value in (("q_src", src), ("q_dst", dst), ("qn_dst", ndst), ("rot_flat", rot_flat), ("rot_nb", rot_nb),
                            ("rot_end", rot_end), ("rot_comp", rot_comp)):
            self.register_buffer(name, torch.tensor(value, dtype=torch.long), persistent=False)
        self.register_buffer("rot_sign", torch.tensor(rot_sign, dtype=f64), persistent=False)
        self.log_theta = nn.Parameter(torch.tensor([math.log(bending_m4_s2), math.log(stretch_m2_s2),
                                                    math.log(damping_1_s), math.log(friction)], dtype=f64))
        lo = [math.log(BOUNDS[k][0]) for k in BOUNDS]
        hi = [math.log(BOUNDS[k][1]) for k in BOUNDS]
        self.register_buffer("log_lo", torch.tensor(lo, dtype=f64), persistent=False)
        self.register_buffer("log_hi", torch.tensor(hi, dtype=f64), persistent=False)

    def theta(self) -> Tensor:
        """(4,) bending k_b m⁴/s², stretch k_s m²/s², damping c 1/s, friction μ (per unit ρA), inside BOUNDS."""
        return torch.exp(torch.maximum(torch.minimum(self.log_theta, self.log_hi), self.log_lo))

    @torch.jit.export
    def theta_dict(self) -> dict[str, float]:
        t = self.theta().detach()
        return {"bending_m4_s2": float(t[0]), "stretch_m2_s2": float(t[1]), "damping_1_s": float(t[2]),
                "friction": float(t[3]) if self.surface else 0.0}

    def forward(self, history: Tensor, control: Tensor) -> tuple[Tensor, Tensor]:
        N, d = self.N, self.d
        Nd = N * d
        x = history[:, -1].to(torch.float64)
        B = x.shape[0]
        vf = (x - history[:, -2].to(torch.float64)).reshape(B, Nd) / self.dt_s
        th = self.theta()
        kb, ks, c, mu = th[0], th[1], th[2], th[3]
        h, al = self.dt_s, self.alpha
        # stretch: segment forces and stiffness blocks (tangent stiffness, compression's geometric part dropped)
        e = x[:, 1:] - x[:, :-1]
        ln = torch.sqrt((e * e).sum(-1) + 1e-18)  # (B, N−1)
        eh = e / ln.unsqueeze(-1)
        f = (ks * (ln / self.rest - 1.0)).unsqueeze(-1) * eh  # (B, N−1, d), on node k towards k+1
        outer = eh.unsqueeze(-1) * eh.unsqueeze(-2)
        slack = torch.clamp(1.0 - self.rest / ln, min=0.0).view(B, N - 1, 1, 1)
        Hs = (ks / self.rest).view(1, N - 1, 1, 1) * (slack * self.eye_d + (1.0 - slack) * outer)
        K = torch.zeros(B, Nd * Nd, dtype=x.dtype).index_add_(1, self.q_dst, Hs.reshape(B, -1).index_select(1, self.q_src) * self.q_sign)
        K = K.view(B, Nd, Nd) + kb * self.bendK
        # forces: stretch, bending, gravity, damping
        F = torch.matmul(f.reshape(B, (N - 1) * d), self.Gd) - kb * torch.matmul(x.reshape(B, Nd), self.bendK) \
            + self.grav_force - c * self.mflat * vf
        A = (1.0 + al * h * c) * self.mass_diag + (al * al * h * h) * K
        if self.surface:  # regularised Coulomb friction, linearised implicitly (stable at rest and at 10 Hz)
            v = vf.view(B, N, d)
            s = (v * v).sum(-1, keepdim=True) + self.v_eps_m_s ** 2  # (B, N, 1)
            coef = (mu * self.g_normal) * self.mass.view(1, N, 1) / torch.sqrt(s)
            F = F - (coef * v).reshape(B, Nd)
            Df = coef.unsqueeze(-1) * (self.eye_d - v.unsqueeze(-1) * v.unsqueeze(-2) / s.unsqueeze(-1))  # (B, N, d, d)
            A = A + (al * h) * torch.zeros(B, Nd * Nd, dtype=x.dtype).index_copy_(1, self.qn_dst, Df.reshape(B, N * d * d)).view(B, Nd, Nd)
        b = h * (F - (al * h) * torch.matmul(K, vf.unsqueeze(-1)).squeeze(-1))
        # constrained rows: the step's velocity v + α·Δv equals the prescribed one (P·u; 0 for fixed markers), so
        # Δv_c = (P·u − v_c)/α there, and ∂Δv_c/∂u = P/α; one solve gives Δv and its u-derivative (the Jacobian / α)
        S = self.free_dof
        if self.n_rot > 0:  # clamped neighbours: P depends on the current positions (rotation about the held marker)
            r = (x.index_select(1, self.rot_nb) - x.index_select(1, self.rot_end)).gather(2, self.rot_comp.view(1, -1, 1).expand(B, -1, 1))
            P = self.P.reshape(1, Nd * self.n_u).repeat(B, 1).index_add_(1, self.rot_flat, r.squeeze(-1) * self.rot_sign)
            P = P.view(B, Nd, self.n_u)
        else:
            P = self.P.unsqueeze(0).expand(B, Nd, self.n_u)
        dvc = (1.0 - S) * (torch.matmul(P, control.to(torch.float64).unsqueeze(-1)).squeeze(-1) - vf) / al
        R = torch.cat([dvc.unsqueeze(-1), P / al], dim=-1)  # (B, Nd, 1+n_u)
        rhs = S.view(1, Nd, 1) * (torch.cat([b.unsqueeze(-1), torch.zeros_like(R[..., 1:])], dim=-1) - torch.matmul(A, R)) + R
        sol = al * torch.linalg.solve_ex(A * self.free_outer + self.fixed_diag, rhs, check_errors=False)[0]
        vel = (vf + sol[..., 0]).reshape(B, N, d)
        return vel.to(torch.float32), sol[..., 1:].to(torch.float32)


def rollout_rod(rod: RodStep, history: Tensor, controls: Tensor) -> Tensor:
    """history (B, m+1, N, d), controls (B, H, n_u) → the rod's own H-step rollout (B, H, N, d) (differentiable)."""
    hist = history.to(torch.float64)
    out = []
    for k in range(controls.shape[1]):
        vel, _ = rod(hist, controls[:, k])
        nxt = hist[:, -1] + rod.dt_s * vel.to(torch.float64)
        out.append(nxt)
        hist = torch.cat([hist[:, 1:], nxt.unsqueeze(1)], dim=1)
    return torch.stack(out, dim=1)


def identify(rod: RodStep, history: Tensor, controls: Tensor, future: Tensor, weight: Tensor, iterations: int = 60,
             batch: int = 512, seed: int = 0) -> list[float]:
    """Fit θ (in place) to recorded windows: mean squared error of the rod's own H-step rollout (H = controls' steps).

    history (S, m+1, N, d), controls (S, H, n_u), future (S, H, N, d) m, weight (S, H, N, 1) (1: a labelled free marker).
    L-BFGS (strong Wolfe line search) on log θ over a seeded subsample of ``batch`` windows, at most ``iterations``
    function evaluations: four smooth parameters, so a quasi-Newton method converges where Adam crawls along the
    damping–friction valley. Returns the loss (m², mean over weighted markers) at each evaluation. Only θ moves.
    """
    gen = torch.Generator().manual_seed(seed)
    S = history.shape[0]
    idx = torch.randperm(S, generator=gen)[:min(batch, S)]
    hist, ctrl, fut = history[idx].to(torch.float64), controls[idx].to(torch.float64), future[idx].to(torch.float64)
    w = weight[idx].to(torch.float64)
    wsum = w.sum().clamp(min=1.0)
    losses: list[float] = []

    def loss_fn() -> Tensor:
        pred = rollout_rod(rod, hist, ctrl)
        return (((pred - fut) ** 2).sum(-1, keepdim=True) * w).sum() / wsum

    with torch.no_grad():
        scale = 1.0 / max(float(loss_fn()), 1e-30)  # L-BFGS tolerances are absolute: work on a loss of order 1
    opt = torch.optim.LBFGS([rod.log_theta], lr=1.0, max_iter=iterations, max_eval=iterations, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-9, tolerance_change=1e-12)

    def closure() -> Tensor:
        opt.zero_grad(set_to_none=True)
        loss = loss_fn()
        losses.append(float(loss.detach()))
        (loss * scale).backward()
        return loss * scale

    opt.step(closure)
    with torch.no_grad():
        rod.log_theta.copy_(torch.maximum(torch.minimum(rod.log_theta, rod.log_hi), rod.log_lo))
    return losses
