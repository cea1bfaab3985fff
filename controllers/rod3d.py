"""A 3D discrete elastic rod held at both ends by two grippers, and the two-arm cell's physical `Predictor` on it.

`Rod3DSim` — a discrete rod in 3D, batched over B rods, SI, in torch float64 (so it is differentiable in its parameters
`Rod3DParams`: EI, GJ, EA, ρA, damping, friction — issue 13 identifies them from data; under ``torch.no_grad()`` it is the
predictor's fast path). It is our own model, written after Bergou et al. "Discrete elastic rods" (2008) for the
twist; it is a different model from the PyBullet plant (`sim_rig.fiber`, a capsule chain) and reads nothing of it.

- Nodes: [ghost_0, 0, 1, …, S, ghost_1] (padded, n = S + 3); edge j joins nodes j and j+1; rest lengths l_j of the
  S physical edges are given per rod (non-uniform spacing is first-class). Each ghost edge lies inside a gripper along
  the clamp tangent (length = the adjacent edge's), so a gripper holds the end position and tangent (clamped end).
  With ``clamped_end=False`` the last end is free (a cantilever): its ghost is decoupled.
- Bending: E_b = EI Σ_i |e_i/l_i − e_{i−1}/l_{i−1}|² / (l_{i−1} + l_i), over inner nodes (≈ Σ EI φ_i²/(2 l̄_i) for an
  inextensible chain, φ the turning angle, l̄ the Voronoi length; the discrete curvature of Bergou et al. to second
  order in φ). It is *linear* in the positions, so its stiffness matrix is constant. At a clamp vertex only the
  physical half of the Voronoi cell counts (weight 1/l_0 instead of 1/(l_g + l_0)), like `sim_rig.fiber`'s 2 EI/l clip
  joint: the cantilever test checks the resulting O(h²) tip deflection.
- Stretching: axial springs of the real EA/l_j, with their tangent stiffness (axial + the geometric term of edges in
  tension) inside the linearly implicit solve: measured strain < 1e-4 (tests/test_rod3d.py).
- Twist: isotropic cross-section and quasi-static twist (twist waves are ~1000× faster than a 0.1 s tick), so the twist
  is uniform and the twist energy is E_t = GJ Φ² / (2 L) with Φ the total twist between the clamps' material frames
  (the end frame against the start frame parallel-transported along the centreline, `twist_angle`). Φ is carried
  through a step incrementally: dΦ = ∇Φ·dx (the holonomy gradient of Bergou et al., eq. for ∇ψ) + (ω_1·t_1 − ω_0·t_0) dt
  (the grippers' roll about their tangents); the force −GJ Φ ∇Φ / L enters the implicit solve linearised (its
  stiffness GJ ∇Φ ∇Φᵀ / L, rank one), so the result does not depend on the substep count.
- Gravity −z; damping: Rayleigh c_K·K_bend plus a mass-proportional drag c_M·M (air, 1/s).
- Table (optional): the plane z = table_z + radius for the centreline. Nodes on it carry a stiff unilateral penalty on
  z (active while pressed, released once the solve lifts them) and regularised Coulomb friction on x, y, lagged
  implicit: coefficient μ m g / max(|v_xy|, v_eps) (normal force taken as the node's weight).
- Time: one tick in `substeps` linearly implicit Euler steps (M/h² + C/h + K) Δx = f + M v/h with the prescribed
  nodes' displacements moved to the right-hand side. ``inertia=False`` drops M (and the material damping): each
  substep is then a Newton step of the statics with the grippers moved by the substep's share, followed by
  `final_iterations` Newton steps at the final grip poses — the quasi-static rod, which the predictor uses.

`Rod3DPredictor` — a `coiler.core.interfaces.Predictor` for the two-arm cell (d = 3, n_u = 12 = [arm-0 twist,
arm-1 twist], each (v, ω) of the TCP point in the table frame). See its docstring for the written-down assumptions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch
from scipy.interpolate import CubicSpline

from coiler.core.constants import G_M_S2
from coiler.core.schemas import FiberConfig
from coiler.core.types import Pose

Tensorish = float | torch.Tensor


@dataclass(frozen=True)
class Rod3DParams:
    """Material of a rod (SI). Each field is a float or a tensor broadcastable to (B,) (requires_grad allowed)."""

    bending_stiffness_nm2: Tensorish  # EI
    torsional_stiffness_nm2: Tensorish  # GJ
    axial_stiffness_n: Tensorish  # EA
    mass_per_length_kg_m: Tensorish  # ρA
    friction: Tensorish = 0.3  # table Coulomb μ
    damping_s: Tensorish = 2e-3  # Rayleigh stiffness-proportional coefficient c_K (s)
    drag_1_s: Tensorish = 0.5  # mass-proportional damping c_M (1/s)
    radius_m: float = 0.5e-3

    @staticmethod
    def from_config(cfg: FiberConfig, stiffness_scale: float = 1.0, friction: float | None = None,
                    damping_scale: float = 1.0) -> Rod3DParams:
        """The nominal material of a fiber file (optionally scaled); c_K = damping_ratio × 2e-3 s as in `rod_model`."""
        return Rod3DParams(
            bending_stiffness_nm2=cfg.bending_stiffness_nm2 * stiffness_scale,
            torsional_stiffness_nm2=cfg.torsional_stiffness_nm2 * stiffness_scale,
            axial_stiffness_n=cfg.youngs_modulus_pa * cfg.area_m2 * stiffness_scale,
            mass_per_length_kg_m=cfg.mass_per_length_kg_m,
            friction=float(cfg.friction if friction is None else friction),
            damping_s=cfg.damping_ratio * damping_scale * 2e-3,
            radius_m=0.5 * cfg.diameter_m,
        )


def _t(v, B: int) -> torch.Tensor:
    t = torch.as_tensor(v, dtype=torch.float64)
    return t.expand(B) if t.dim() == 0 else t.reshape(B)


def rotate(vecs: torch.Tensor, rotvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues: vecs (B, K, 3) rotated by the rotation vectors rotvec (B, 3)."""
    ang = torch.linalg.norm(rotvec, dim=-1, keepdim=True)  # (B, 1)
    k = rotvec / torch.clamp(ang, min=1e-300)
    c, s = torch.cos(ang)[:, None], torch.sin(ang)[:, None]
    k = k[:, None, :]
    kxv = torch.cross(k.expand_as(vecs), vecs, dim=-1)
    kdv = (k * vecs).sum(-1, keepdim=True)
    return vecs * c + kxv * s + k * kdv * (1.0 - c)


def holonomy_gradient(x: torch.Tensor) -> torch.Tensor:
    """∇Φ (B, n, 3): the gradient of the total twist `twist_angle` w.r.t. the node positions x (B, n, 3), the clamps'
    material vectors held (parallel-transported in time). From the discrete curvature binormals
    κb_i = 2 t_{i−1} × t_i / (1 + t_{i−1}·t_i): each inner node i gives −κb_i/(2|e_{i−1}|) to node i−1, +κb_i/(2|e_i|) to
    node i+1 and minus their sum to node i (Bergou et al. 2008, the holonomy ψ, with Φ = −Σψ; sign checked against
    finite differences of `twist_angle` in tests/test_rod3d.py)."""
    e = x[:, 1:] - x[:, :-1]
    ln = torch.linalg.norm(e, dim=-1, keepdim=True)
    t = e / ln
    ta, tb = t[:, :-1], t[:, 1:]
    kb = 2.0 * torch.cross(ta, tb, dim=-1) / (1.0 + (ta * tb).sum(-1, keepdim=True))
    a = -kb / (2.0 * ln[:, :-1])
    c = kb / (2.0 * ln[:, 1:])
    pad = torch.nn.functional.pad
    return pad(a, (0, 0, 0, 2)) + pad(c, (0, 0, 2, 0)) - pad(a + c, (0, 0, 1, 1))


def _cross(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs ~20 µs a call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def twist_angle(nodes_m: np.ndarray, d_start: np.ndarray, d_end: np.ndarray) -> float:
    """Total twist Φ (rad, in (−π, π]) of a polyline (n, 3) between a material vector d_start ⊥ its first edge and
    d_end ⊥ its last edge: d_start parallel-transported edge to edge, then the signed angle to d_end about the last
    edge's tangent."""
    e = np.diff(np.asarray(nodes_m, float), axis=0)
    t = e / np.linalg.norm(e, axis=1, keepdims=True)
    u = np.asarray(d_start, float) - t[0] * float(np.dot(d_start, t[0]))
    u /= np.linalg.norm(u)
    for a, b in zip(t[:-1], t[1:]):
        axis = _cross(a, b)
        s, c = math.sqrt(float(axis @ axis)), float(a @ b)
        if s > 1e-14:
            k = axis / s
            u = u * c + _cross(k, u) * s + k * float(k @ u) * (1.0 - c)
    tl = t[-1]
    de = np.asarray(d_end, float) - tl * float(np.dot(d_end, tl))
    return math.atan2(float(_cross(u, de) @ tl), float(u @ de))


@dataclass
class RodState:
    """A batch of rods: x, v (B, n, 3) padded nodes (m, m/s); ends: grip positions (B, 2, 3) m and clamp tangents
    (B, 2, 3) (unit, both along the fiber from start to end); twist_rad (B,) total twist Φ."""

    x: torch.Tensor
    v: torch.Tensor
    grip_m: torch.Tensor
    tangent: torch.Tensor
    twist_rad: torch.Tensor


class Rod3DSim:
    """Batched 3D discrete rod, both ends held by grippers (see the module docstring).

    rest_lengths_m: (S,) or (B, S) physical edge rest lengths; params: `Rod3DParams`; table_z_m: the table top
    (None: no table); clamped_end: False frees the last end (cantilever); twist: include the quasi-static twist;
    contact_stiffness_n_m: the table's penalty; final_iterations: Newton steps after a quasi-static tick.
    """

    def __init__(self, rest_lengths_m, params: Rod3DParams, batch: int, substeps: int = 8, table_z_m: float | None = 0.0,
                 clamped_end: bool = True, twist: bool = True, v_eps_m_s: float = 1e-3, gravity_m_s2: float = G_M_S2,
                 contact_stiffness_n_m: float = 1e3, final_iterations: int = 1):
        B = int(batch)
        rest = torch.as_tensor(rest_lengths_m, dtype=torch.float64)
        rest = rest.expand(B, -1) if rest.dim() == 1 else rest
        if rest.shape[0] != B or rest.shape[1] < 2:
            raise ValueError(f"rest_lengths_m must be (S,) or ({B}, S) with S >= 2, got {tuple(rest.shape)}")
        self.B, self.S = B, rest.shape[1]
        self.n = self.S + 3
        self.rest = rest
        self.substeps = int(substeps)
        self.table_z = table_z_m
        self.clamped_end = clamped_end
        self.twist = twist and clamped_end  # a free end carries no twist
        self.v_eps = v_eps_m_s
        self.g = gravity_m_s2
        self.k_contact = contact_stiffness_n_m
        self.final_iterations = int(final_iterations)
        self.set_params(params)

    # ------------------------------------------------------------------------------------------------ set-up
    def set_params(self, params: Rod3DParams) -> None:
        """(Re)build the parameter-dependent matrices (cheap; keeps autograd links to tensor parameters)."""
        B, S, n = self.B, self.S, self.n
        self.params = params
        self.EI, self.GJ = _t(params.bending_stiffness_nm2, B), _t(params.torsional_stiffness_nm2, B)
        self.EA, self.rhoA = _t(params.axial_stiffness_n, B), _t(params.mass_per_length_kg_m, B)
        self.mu, self.c_k, self.c_m = _t(params.friction, B), _t(params.damping_s, B), _t(params.drag_1_s, B)
        self.radius = float(params.radius_m)
        l = self.rest  # (B, S)
        ghost0, ghost1 = l[:, :1], l[:, -1:]
        lp = torch.cat([ghost0, l, ghost1], 1)  # (B, n-1) padded edge lengths
        # bending: w_i = e_i/l_i - e_{i-1}/l_{i-1} at inner nodes i = 1..n-2 (rows), E = EI Σ w_i² c_i
        la, lb = lp[:, :-1], lp[:, 1:]
        wgt = 1.0 / (la + lb)
        wgt = torch.cat([1.0 / lb[:, :1], wgt[:, 1:-1], 1.0 / la[:, -1:]], 1)  # clamp vertices: physical half-cell only
        if not self.clamped_end:
            wgt = torch.cat([wgt[:, :-1], torch.zeros_like(wgt[:, -1:])], 1)
        r = torch.arange(n - 2)
        D = torch.zeros(B, n - 2, n, dtype=torch.float64)
        D[:, r, r] = 1.0 / la
        D[:, r, r + 1] = -(1.0 / la + 1.0 / lb)
        D[:, r, r + 2] = 1.0 / lb
        K0 = 2.0 * torch.einsum("bri,br,brj->bij", D, wgt, D)  # (B, n, n), × EI
        eye3 = torch.eye(3, dtype=torch.float64)
        self.Kb = (self.EI[:, None, None] * K0)  # per coordinate
        self.Kb3 = torch.einsum("bij,kl->bikjl", self.Kb, eye3).reshape(B, 3 * n, 3 * n)
        m_nodes = torch.zeros(B, n, dtype=torch.float64)
        half = 0.5 * l * self.rhoA[:, None]
        m_nodes = m_nodes + torch.nn.functional.pad(half, (1, 2)) + torch.nn.functional.pad(half, (2, 1))
        self.mass = m_nodes  # (B, n), 0 at the ghosts
        # free nodes: 2..S (clamped end) or 2..S+1 (free end); prescribed: ghost0, node0 (+ node S, ghost1)
        self.free = slice(2, S + 1) if self.clamped_end else slice(2, S + 2)

    def mass3(self) -> torch.Tensor:
        return self.mass.repeat_interleave(3, dim=1)

    def boundary(self, grip: torch.Tensor, tangent: torch.Tensor) -> torch.Tensor:
        """Positions of ghost_0, node 0, node S, ghost_1 (B, 4, 3) for grip positions and clamp tangents (B, 2, 3)."""
        lg0, lg1 = self.rest[:, :1, None], self.rest[:, -1:, None]
        return torch.stack([grip[:, 0] - lg0[:, 0] * tangent[:, 0], grip[:, 0], grip[:, 1],
                            grip[:, 1] + lg1[:, 0] * tangent[:, 1]], 1)

    # ------------------------------------------------------------------------------------------------ forces
    def _axial(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Axial force (B, n, 3) and tangent stiffness (B, 3n, 3n) of the physical edges."""
        B, n, S = self.B, self.n, self.S
        d = x[:, 2:S + 2] - x[:, 1:S + 1]
        ln = torch.linalg.norm(d, dim=-1, keepdim=True)
        t = d / ln
        k = (self.EA[:, None] / self.rest)[..., None]  # (B, S, 1)
        tension = k * (ln - self.rest[..., None])  # (B, S, 1), > 0 stretched
        fa = tension * t  # on node a (pulled toward b); -fa on node b
        pad = torch.nn.functional.pad
        f = pad(fa, (0, 0, 1, 2)) - pad(fa, (0, 0, 2, 1))
        tt = t[..., :, None] * t[..., None, :]
        eye = torch.eye(3, dtype=torch.float64)
        blk = k[..., None] * tt + (torch.clamp(tension, min=0.0) / ln)[..., None] * (eye - tt)  # (B, S, 3, 3)
        # block-tridiagonal assembly through diagonal views of (B, n, n, 3, 3): edge e joins nodes e+1, e+2
        K = torch.zeros(B, n, n, 3, 3, dtype=torch.float64)
        diag = pad(blk, (0, 0, 0, 0, 1, 2)) + pad(blk, (0, 0, 0, 0, 2, 1))  # (B, n, 3, 3)
        torch.diagonal(K, 0, 1, 2).copy_(diag.permute(0, 2, 3, 1))
        off = pad(-blk, (0, 0, 0, 0, 1, 1))  # (B, n-1, 3, 3): block (i, i+1) for i = 0..n-2
        torch.diagonal(K, 1, 1, 2).copy_(off.permute(0, 2, 3, 1))
        torch.diagonal(K, -1, 1, 2).copy_(off.permute(0, 2, 3, 1))
        return f, K.permute(0, 1, 3, 2, 4).reshape(B, 3 * n, 3 * n)

    # ------------------------------------------------------------------------------------------------ stepping
    def step(self, state: RodState, twist_u: torch.Tensor, dt_s: float, inertia: bool = True) -> RodState:
        """Advance the batch by dt_s under constant gripper twists twist_u (B, 12) = [v0, ω0, v1, ω1] (table frame,
        TCP points); returns the new state. inertia=False: quasi-static (Newton steps of the statics, see the module
        docstring)."""
        B, n = self.B, self.n
        ht = dt_s / self.substeps
        u = torch.as_tensor(twist_u, dtype=torch.float64).reshape(B, 12)
        v_lin = torch.stack([u[:, 0:3], u[:, 6:9]], 1)
        w0, w1 = u[:, 3:6], u[:, 9:12]
        x, v, grip, phi = state.x, state.v, state.grip_m, state.twist_rad
        tan = state.tangent.to(torch.float64)
        F = self.free
        f0, f1 = 3 * F.start, 3 * F.stop
        m3 = self.mass3()
        ms = 1.0 if inertia else 0.0
        gravity = torch.zeros(B, n, 3, dtype=torch.float64)
        gravity[..., 2] = -self.g
        gravity = gravity * self.mass[..., None]
        zc = None if self.table_z is None else self.table_z + self.radius
        active = None
        if zc is not None:
            active = x[..., 2] <= zc + 1e-4
        Lt = self.rest.sum(1)
        extra = 0 if inertia else self.final_iterations
        for k in range(self.substeps + extra):
            if k == self.substeps:  # quasi-static: Newton iterations with the grippers at their end poses
                v_lin, w0, w1 = torch.zeros_like(v_lin), torch.zeros_like(w0), torch.zeros_like(w1)
            grip = grip + ht * v_lin
            tan = torch.stack([rotate(tan[:, :1], ht * w0)[:, 0], rotate(tan[:, 1:], ht * w1)[:, 0]], 1)
            xb = self.boundary(grip, tan)
            dxb = xb - x[:, [0, 1, n - 2, n - 1]]
            f_ax, Ka = self._axial(x)
            force = -torch.einsum("bij,bjk->bik", self.Kb, x) + f_ax + gravity
            K = self.Kb3 + Ka
            if self.twist:  # E_t = GJ Φ²/(2L), Φ linearised: Φ + roll + ∇Φ·Δx, implicit (rank-one stiffness)
                gphi = holonomy_gradient(x)
                roll = ht * ((w1 * tan[:, 1]).sum(-1) - (w0 * tan[:, 0]).sum(-1))
                kt = self.GJ / Lt
                force = force - (kt * (phi + roll))[:, None, None] * gphi
                gf = gphi.reshape(B, -1)
                K = K + kt[:, None, None] * gf[:, :, None] * gf[:, None, :]
            C = torch.zeros_like(m3)  # diagonal damping (B, 3n)
            A = K.clone()
            if inertia:
                A = A + (self.c_k / ht)[:, None, None] * self.Kb3
                C = C + self.c_m[:, None] * m3
            rhs = force.reshape(B, -1)
            if zc is not None:
                speed = torch.linalg.norm(v[..., :2], dim=-1)
                c_f = torch.where(active, self.mu[:, None] * self.g * self.mass / torch.clamp(speed, min=self.v_eps), 0.0)
                C = C + torch.stack([c_f, c_f, torch.zeros_like(c_f)], -1).reshape(B, -1)
                kz = torch.where(active, self.k_contact, 0.0)
                kz3 = torch.stack([torch.zeros_like(kz), torch.zeros_like(kz), kz], -1).reshape(B, -1)
                rhs = rhs + (kz3 * (zc - x.reshape(B, -1)))  # penalty toward the plane (z rows only)
                C = C + ht * kz3  # so that A gains kz on those rows (C/ht below)
            diag = ms * m3 / ht**2 + C / ht
            rhs = rhs + ms * m3 * v.reshape(B, -1) / ht
            AFF = A[:, f0:f1, f0:f1] + torch.diag_embed(diag[:, f0:f1])
            dxP = torch.zeros(B, n, 3, dtype=torch.float64)
            dxP = torch.cat([dxb[:, :2], dxP[:, 2:n - 2], dxb[:, 2:]], 1).reshape(B, -1)
            if not self.clamped_end:
                dxP = dxP.reshape(B, n, 3)
                dxP = torch.cat([dxP[:, :n - 2], torch.zeros_like(dxP[:, n - 2:])], 1).reshape(B, -1)
            b = rhs[:, f0:f1] - torch.einsum("bij,bj->bi", A[:, f0:f1], dxP)
            dxF = torch.linalg.solve(AFF, b)
            dx = dxP.clone()
            dx = torch.cat([dx[:, :f0], dxF, dx[:, f1:]], 1).reshape(B, n, 3)
            x_new = x + dx
            if not self.clamped_end:  # the decoupled ghost follows the free end's last edge
                x_new = torch.cat([x_new[:, :-1], (2 * x_new[:, -2] - x_new[:, -3])[:, None]], 1)
                dx = x_new - x
            if zc is not None:
                z = x_new[..., 2]
                active = z <= zc  # pressed onto the plane (or below it): contact next substep; lifted: released
                x_new = torch.cat([x_new[..., :2], torch.clamp(z, min=zc)[..., None]], -1)
                dx = x_new - x
            if self.twist:
                phi = phi + (gphi * dx).sum((1, 2)) + roll
            v = dx / ht
            x = x_new
        return RodState(x=x, v=v, grip_m=grip, tangent=tan, twist_rad=phi)


def _end_tangent(p: np.ndarray) -> np.ndarray:
    """Unit tangent at p[0] of the quadratic through p[0], p[1], p[2] (chord-length parameter), pointing to p[1]."""
    s1 = float(np.linalg.norm(p[1] - p[0]))
    s2 = s1 + float(np.linalg.norm(p[2] - p[1]))
    d = -(1.0 / s1 + 1.0 / s2) * p[0] + s2 / (s1 * (s2 - s1)) * p[1] - s1 / (s2 * (s2 - s1)) * p[2]
    return d / np.linalg.norm(d)


def _rotation(q_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = np.asarray(q_xyzw, float) / np.linalg.norm(q_xyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _perpendicular(t: np.ndarray) -> np.ndarray:
    """A unit vector ⊥ t (the basis axis least aligned with t, orthogonalised)."""
    e = np.eye(3)[int(np.argmin(np.abs(t)))]
    d = e - t * float(np.dot(e, t))
    return d / np.linalg.norm(d)


@dataclass(frozen=True)
class _Grasp:
    """How each tool holds its end, in the tool frame: clamp tangent and a material vector ⊥ it; the twist offset."""

    tangent_tool: np.ndarray  # (2, 3)
    material_tool: np.ndarray  # (2, 3)
    twist_ref_rad: float


class Rod3DPredictor:
    """The two-arm cell's physical predictor: history (m+1, N, 3) m, control (12,) → velocities (N, 3) m/s.

    control = [arm-0 twist, arm-1 twist], each (vx, vy, vz m/s, ωx, ωy, ωz rad/s) of the TCP point, table frame; arm 0
    holds marker 0, arm 1 marker N−1. Gripper poses (TCP = grip point) come from the arms' kinematics through
    `set_grippers` (or the ``gripper_poses`` keyword); nothing of the simulator is read.

    Per call the perceived keypoints are rebuilt into a rod (`sub` nodes per marker interval on the cubic through the
    markers whose end tangents are the clamps'), with the grip points as its ends, and one tick of the quasi-static rod
    (`Rod3DSim`, ``inertia=False``; ``dynamic=True``: with inertia, from rest) is simulated under the twist, at the
    fiber file's nominal material. The Jacobian is by forward differences, all 12 + 2 rollouts in one batch.
    Written-down assumptions:
    - grasp: at the first call after `reset()` the fiber's end tangents (second-order estimate from the first/last
      three keypoints) are stored in each tool's frame; afterwards each tool holds its tangent rigidly (the rig clamps
      both ends). The twist at that first call is zero (the rig resets the fiber untwisted); later twist is the total
      twist between the tools' material frames relative to it, in (−π, π].
    - rest lengths are the rebuilt curve's own segment lengths (the rod starts unstretched; irregular marker spacing
      passes through), mass ρA per length.
    - the rebuilt rod is not exactly in equilibrium (the keypoints are noisy and the model is not the plant), so the
      motion under zero twist is subtracted: the prediction is the motion caused by the twist. Markers 0 and N−1 then
      move exactly with the TCPs.
    - table contact: the plane z = table_z_m (nodes below it, from noise, are lifted onto it), normal force = weight.
    """

    m = 0
    d = 3
    n_u = 12

    def __init__(self, fiber: FiberConfig, dt_s: float = 0.1, sub: int = 2, substeps: int = 6, table_contact: bool = True,
                 table_z_m: float = 0.0, twist: bool = True, dynamic: bool = False, fd_step: np.ndarray | None = None,
                 params: Rod3DParams | None = None) -> None:
        self.fiber = fiber
        self.params = params or Rod3DParams.from_config(fiber)
        self.dt_s = float(dt_s)
        self.sub = int(sub)
        self.substeps = int(substeps)
        self.table_z = float(table_z_m) if table_contact else None
        self.twist = bool(twist)
        self.dynamic = bool(dynamic)
        self.N = fiber.n_markers
        one = np.array([2e-3, 2e-3, 2e-3, 2e-2, 2e-2, 2e-2])
        self.fd_step = np.concatenate([one, one]) if fd_step is None else np.asarray(fd_step, float).reshape(12)
        self._poses: tuple[Pose, Pose] | None = None
        self._grasp: _Grasp | None = None

    # ------------------------------------------------------------------------------------------------ set-up
    def reset(self) -> None:
        """A new trial: the grasp is re-calibrated at the next call."""
        self._grasp = None

    def set_grippers(self, poses: Sequence[Pose]) -> None:
        """The two TCP poses (arm 0 first, table frame) of this tick, from the arms' kinematics."""
        if len(poses) != 2:
            raise ValueError(f"Rod3DPredictor: expected 2 gripper poses, got {len(poses)}")
        self._poses = (poses[0], poses[1])

    # ------------------------------------------------------------------------------------------------ Predictor
    def predict(self, history: np.ndarray, control: np.ndarray, gripper_poses: Sequence[Pose] | None = None) -> np.ndarray:
        u = np.asarray(control, float).reshape(1, 12)
        return self._rollout(history, u, gripper_poses)[0]

    def jacobian(self, history: np.ndarray, control: np.ndarray,
                 gripper_poses: Sequence[Pose] | None = None) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(control, float).reshape(12)
        controls = np.vstack([u, u + np.diag(self.fd_step)])
        v = self._rollout(history, controls, gripper_poses).reshape(len(controls), -1)
        J = ((v[1:] - v[0]) / self.fd_step[:, None]).T
        return v[0].reshape(self.N, 3), J

    # ------------------------------------------------------------------------------------------------ internals
    def rod_from_keypoints(self, keypoints_m: np.ndarray, poses: Sequence[Pose]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The rebuilt rod: padded nodes (S+3, 3), rest lengths (S,), clamp tangents (2, 3), twist Φ (rad)."""
        kp = np.asarray(keypoints_m, float).reshape(self.N, 3).copy()
        R = [_rotation(p.quaternion_xyzw) for p in poses]
        kp[0], kp[-1] = np.asarray(poses[0].position_m, float), np.asarray(poses[1].position_m, float)
        if self.table_z is not None:
            kp[:, 2] = np.maximum(kp[:, 2], self.table_z + self.params.radius_m)
        if self._grasp is None:
            t0 = _end_tangent(kp[:3])
            t1 = -_end_tangent(kp[::-1][:3])
            tt = np.stack([R[0].T @ t0, R[1].T @ t1])
            grasp = _Grasp(tangent_tool=tt, material_tool=np.stack([_perpendicular(tt[0]), _perpendicular(tt[1])]), twist_ref_rad=0.0)
        else:
            grasp = self._grasp
        tan = np.stack([R[0] @ grasp.tangent_tool[0], R[1] @ grasp.tangent_tool[1]])
        seg = np.linalg.norm(np.diff(kp, axis=0), axis=1)
        if not np.all(seg > 1e-6):
            raise ValueError("Rod3DPredictor: two consecutive keypoints coincide")
        s = np.concatenate([[0.0], np.cumsum(seg)])
        spline = CubicSpline(s, kp, bc_type=((1, tan[0]), (1, tan[1])))
        frac = np.arange(self.sub) / self.sub
        s_nodes = np.concatenate([s[:-1, None] + frac[None] * seg[:, None], s[-1:, None]], axis=None)
        nodes = spline(s_nodes)
        if self.table_z is not None:
            nodes[:, 2] = np.maximum(nodes[:, 2], self.table_z + self.params.radius_m)
        rest = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        x = np.vstack([nodes[0] - rest[0] * tan[0], nodes, nodes[-1] + rest[-1] * tan[1]])
        mat = [R[0] @ grasp.material_tool[0], R[1] @ grasp.material_tool[1]]
        phi = twist_angle(x, mat[0], mat[1])
        if self._grasp is None:
            self._grasp = replace(grasp, twist_ref_rad=phi)
        phi = (phi - self._grasp.twist_ref_rad + math.pi) % (2.0 * math.pi) - math.pi
        return x, rest, tan, phi

    def _rollout(self, history: np.ndarray, controls: np.ndarray, gripper_poses: Sequence[Pose] | None) -> np.ndarray:
        """Marker velocities (B, N, 3) for each control row, minus those under zero twist."""
        poses = gripper_poses if gripper_poses is not None else self._poses
        if poses is None:
            raise ValueError("Rod3DPredictor: no gripper poses (call set_grippers(poses) or pass gripper_poses=)")
        h = np.asarray(history, float)
        kp = h[-1] if h.ndim == 3 else h
        x, rest, tan, phi = self.rod_from_keypoints(kp, poses)
        controls = np.vstack([np.zeros(12), controls])
        B = len(controls)
        with torch.no_grad():
            sim = Rod3DSim(rest, self.params, B, substeps=self.substeps, table_z_m=self.table_z, twist=self.twist)
            xt = torch.as_tensor(x, dtype=torch.float64).expand(B, -1, -1).clone()
            state = RodState(x=xt, v=torch.zeros_like(xt),
                             grip_m=torch.as_tensor(x[[1, -2]], dtype=torch.float64).expand(B, -1, -1).clone(),
                             tangent=torch.as_tensor(tan, dtype=torch.float64).expand(B, -1, -1).clone(),
                             twist_rad=torch.full((B,), phi, dtype=torch.float64))
            out = sim.step(state, torch.as_tensor(controls), self.dt_s, inertia=self.dynamic)
            idx = 1 + self.sub * np.arange(self.N)
            vel = ((out.x[:, idx] - xt[:, idx]) / self.dt_s).numpy()
        return vel[1:] - vel[0]
