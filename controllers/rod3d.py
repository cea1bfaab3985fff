"""The discrete elastic rod (the project's one rod), held at both ends, and the two-arm cell's physical `Predictor` on it.

It is the only rod implementation: `pure_physical` in both cells (`controllers.planar_physical` lays it on the table),
`rod_physical` (the same, one tick from rest) and the synthetic predictor data (`coiler.predictor.synthetic`) run it, at
the material of the one fiber → rod mapping (`coiler.core.rod_material`).

`Rod3DSim` — a discrete rod in 3D, batched over B rods, SI. One implementation, two array backends: torch float64
(differentiable in its parameters `Rod3DParams`: EI, GJ, EA, ρA, damping, drag, friction — for issue 13's
identification from data) and numpy (the same arithmetic, agreeing to round-off, 2–3× faster at the predictor's
small batches). It is our own model, written after Bergou et al. "Discrete elastic rods" (2008) for the twist; it is
a different model from the PyBullet plant (`sim_rig.fiber`, a capsule chain) and reads nothing of it.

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
  tension) inside the linearly implicit solve (no projection): the strain left is the linearisation's, ~ speed²:
  < 3e-5 at the MPC's gripper speeds (5 cm/s, 0.5 rad/s), < 5e-4 at 0.2 m/s and 2 rad/s (tests/test_rod3d.py).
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
  `final_iterations` Newton steps at the final grip poses — the quasi-static rod. (Newton steps of a near-mechanism —
  a chain with EI → 0 — far from equilibrium can diverge; settle such a rod with inertia and drag first.)
- Solve: only the free nodes' rows are assembled. numpy: without the twist term the free-free block is banded
  (bending couples nodes two apart: half-bandwidth 8), assembled as a band, and each rod's step is a banded LU
  (LAPACK gbsv), plus Sherman–Morrison for the rank-one twist stiffness when the twist is on; torch solves the same
  system densely (differentiable). Rods of a batch that share their rest lengths share one bending matrix. The banded
  and dense solves agree to round-off (~1e-13 m).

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
from scipy.linalg.lapack import dgbsv

from coiler.core.constants import G_M_S2
from coiler.core.geometry import quat_matrix
from coiler.core.rod_material import rod_material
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
        """The material of a fiber file (optionally scaled), by the one mapping `coiler.core.rod_material`."""
        m = rod_material(cfg, stiffness_scale=stiffness_scale, friction=friction, damping_scale=damping_scale)
        return Rod3DParams(bending_stiffness_nm2=m.bending_stiffness_nm2, torsional_stiffness_nm2=m.torsional_stiffness_nm2,
                           axial_stiffness_n=m.axial_stiffness_n, mass_per_length_kg_m=m.mass_per_length_kg_m,
                           friction=m.friction, damping_s=m.damping_s, radius_m=m.radius_m)


_BANDWIDTH = 8  # half-bandwidth of a step's matrix without the twist term: bending couples nodes i, i ± 2 (3 DOFs each)


class _NumpyOps:
    """The few array operations the rod needs, on numpy (the predictor's path: ~1 µs an operation, no autograd)."""

    lib = np

    @staticmethod
    def asarray(v):
        return np.asarray(v, dtype=np.float64)

    @staticmethod
    def zeros(*shape):
        return np.zeros(shape)

    @staticmethod
    def norm(a):
        return np.sqrt((a * a).sum(-1, keepdims=True))

    @staticmethod
    def cross(a, b):
        return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                         a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)

    @staticmethod
    def cat(seq, axis):
        return np.concatenate(seq, axis=axis)

    @staticmethod
    def stack(seq, axis):
        return np.stack(seq, axis=axis)

    @staticmethod
    def pad_nodes(a, before: int, after: int):
        """Zeros before / after along axis 1 (the node or edge axis)."""
        out = np.zeros((a.shape[0], a.shape[1] + before + after, *a.shape[2:]))
        out[:, before:before + a.shape[1]] = a
        return out

    @staticmethod
    def clamp_min(a, lo: float):
        return np.maximum(a, lo)

    @staticmethod
    def maximum(a, b):
        return np.maximum(a, b)

    @staticmethod
    def to_float(mask):
        return mask.astype(np.float64)

    @staticmethod
    def repeat3(a):
        return np.repeat(a, 3, axis=1)

    @staticmethod
    def solve(A, b):
        return np.linalg.solve(A, b[..., None])[..., 0]

    @staticmethod
    def add_diagonal(A, d):
        A = A.copy()
        i = np.arange(A.shape[-1])
        A[:, i, i] += d
        return A

    @staticmethod
    def batch(v, B: int):
        a = np.asarray(v, dtype=np.float64)
        return np.broadcast_to(a, (B,)).copy() if a.ndim == 0 else a.reshape(B)


class _TorchOps:
    """The same operations on torch float64 tensors (differentiable in the parameters)."""

    lib = torch

    @staticmethod
    def asarray(v):
        return torch.as_tensor(v, dtype=torch.float64)

    @staticmethod
    def zeros(*shape):
        return torch.zeros(shape, dtype=torch.float64)

    @staticmethod
    def norm(a):
        return torch.linalg.vector_norm(a, dim=-1, keepdim=True)

    @staticmethod
    def cross(a, b):
        return torch.linalg.cross(a, b)

    @staticmethod
    def cat(seq, axis):
        return torch.cat(seq, dim=axis)

    @staticmethod
    def stack(seq, axis):
        return torch.stack(seq, dim=axis)

    @staticmethod
    def pad_nodes(a, before: int, after: int):
        return torch.nn.functional.pad(a, (0, 0) * (a.dim() - 2) + (before, after))

    @staticmethod
    def clamp_min(a, lo: float):
        return torch.clamp(a, min=lo)

    @staticmethod
    def maximum(a, b):
        return torch.maximum(a, b)

    @staticmethod
    def to_float(mask):
        return mask.to(torch.float64)

    @staticmethod
    def repeat3(a):
        return torch.repeat_interleave(a, 3, dim=1)

    @staticmethod
    def solve(A, b):
        return torch.linalg.solve(A, b)

    @staticmethod
    def solve_rank1(A, c, g, b, bw: int):
        """x with (A + c g gᵀ) x = b (dense: differentiable; ``bw`` unused)."""
        return torch.linalg.solve(A + (c[:, None] * g)[:, :, None] * g[:, None, :], b)

    @staticmethod
    def add_diagonal(A, d):
        return A + torch.diag_embed(d)

    @staticmethod
    def batch(v, B: int):
        t = torch.as_tensor(v, dtype=torch.float64)
        return t.expand(B) if t.dim() == 0 else t.reshape(B)


def _solve_band_rank1(ab: np.ndarray, c: np.ndarray, g: np.ndarray, b: np.ndarray, bw: int) -> np.ndarray:
    """x with (A + c g gᵀ) x = b per batch row, A (B, n, n) banded (half-bandwidth bw) given in LAPACK gbsv's layout ab
    (B, 3bw+1, n): A[i, j] at ab[2bw + i − j, j], rows 0..bw−1 room for the LU's fill (overwritten). Banded LU for
    [b, g], then Sherman–Morrison: O(n·bw²) instead of the dense O(n³)."""
    B, n = b.shape
    rhs = np.stack([b, g], 2)  # (B, n, 2)
    yz = np.empty((B, n, 2))
    for k in range(B):
        _, _, yz[k], info = dgbsv(bw, bw, ab[k], rhs[k], overwrite_ab=1, overwrite_b=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"rod step: singular system (gbsv info {info})")
    y, z = yz[..., 0], yz[..., 1]
    cz = c[:, None] * z
    return y - cz * ((g * y).sum(1) / (1.0 + (g * cz).sum(1)))[:, None]


def _solve_band(ab: np.ndarray, b: np.ndarray, bw: int) -> np.ndarray:
    """x with A x = b per batch row, A banded in gbsv's layout ab (B, 3bw+1, n) (overwritten): a banded LU."""
    x = np.empty_like(b)
    for k in range(b.shape[0]):
        _, _, x[k], info = dgbsv(bw, bw, ab[k], b[k], overwrite_ab=1, overwrite_b=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"rod step: singular system (gbsv info {info})")
    return x


_BAND_CACHE: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def _band_index(n: int, bw: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the entries of an n × n matrix within half-bandwidth bw (memoised: a pure function of n, bw)."""
    key = (n, bw)
    if key not in _BAND_CACHE:
        i, j = np.nonzero(np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= bw)
        _BAND_CACHE[key] = (i, j)
    return _BAND_CACHE[key]


def _ops(a):
    return _NumpyOps if isinstance(a, np.ndarray) else _TorchOps


def rotate(vecs, rotvec):
    """Rodrigues: vecs (B, K, 3) rotated by the rotation vectors rotvec (B, 3) or (B, K, 3) (numpy or torch)."""
    xp = _ops(vecs)
    k = rotvec if rotvec.ndim == 3 else rotvec[:, None, :]
    ang = xp.norm(k)
    k = k / xp.clamp_min(ang, 1e-300)
    c, s = xp.lib.cos(ang), xp.lib.sin(ang)
    return vecs * c + xp.cross(k, vecs) * s + k * xp.lib.sum(k * vecs, -1)[..., None] * (1.0 - c)


def holonomy_gradient(x):
    """∇Φ (B, n, 3): the gradient of the total twist `twist_angle` w.r.t. the node positions x (B, n, 3), the clamps'
    material vectors held (parallel-transported in time). From the discrete curvature binormals
    κb_i = 2 t_{i−1} × t_i / (1 + t_{i−1}·t_i): each inner node i gives −κb_i/(2|e_{i−1}|) to node i−1, +κb_i/(2|e_i|) to
    node i+1 and minus their sum to node i (Bergou et al. 2008, the holonomy ψ, with Φ = −Σψ; sign checked against
    finite differences of `twist_angle` in tests/test_rod3d.py). numpy or torch."""
    xp = _ops(x)
    e = x[:, 1:] - x[:, :-1]
    ln = xp.norm(e)
    t = e / ln
    ta, tb = t[:, :-1], t[:, 1:]
    kb = 2.0 * xp.cross(ta, tb) / (1.0 + xp.lib.sum(ta * tb, -1)[..., None])
    a = -kb / (2.0 * ln[:, :-1])
    c = kb / (2.0 * ln[:, 1:])
    return xp.pad_nodes(a, 0, 2) + xp.pad_nodes(c, 2, 0) - xp.pad_nodes(a + c, 1, 1)


def twist_angle(nodes_m: np.ndarray, d_start: np.ndarray, d_end: np.ndarray) -> float:
    """Total twist Φ (rad, in (−π, π]) of a polyline (n, 3) between a material vector d_start ⊥ its first edge and
    d_end ⊥ its last edge: d_start parallel-transported edge to edge, then the signed angle to d_end about the last
    edge's tangent. (Plain floats: the transport is sequential, and 3-vectors as numpy arrays cost ~20× more.)"""
    e = np.diff(np.asarray(nodes_m, float), axis=0)
    t = (e / np.linalg.norm(e, axis=1, keepdims=True)).tolist()

    def cross(a, b):
        return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    def perp(d, tt):
        p = dot(d, tt)
        return (d[0] - p * tt[0], d[1] - p * tt[1], d[2] - p * tt[2])

    u = perp([float(c) for c in d_start], t[0])
    for a, b in zip(t[:-1], t[1:]):
        axis = cross(a, b)
        s, c = math.sqrt(dot(axis, axis)), dot(a, b)
        if s > 1e-14:
            k = (axis[0] / s, axis[1] / s, axis[2] / s)
            kxu, ku = cross(k, u), dot(k, u) * (1.0 - c)
            u = (u[0] * c + kxu[0] * s + k[0] * ku, u[1] * c + kxu[1] * s + k[1] * ku, u[2] * c + kxu[2] * s + k[2] * ku)
    de = perp([float(c) for c in d_end], t[-1])
    return math.atan2(dot(cross(u, de), t[-1]), dot(u, de))


@dataclass
class RodState:
    """A batch of rods (numpy arrays or torch tensors, as the sim's backend): x, v (B, n, 3) padded nodes (m, m/s);
    ends: grip positions (B, 2, 3) m and clamp tangents (B, 2, 3) (unit, both along the fiber from start to end);
    twist_rad (B,) total twist Φ."""

    x: np.ndarray | torch.Tensor
    v: np.ndarray | torch.Tensor
    grip_m: np.ndarray | torch.Tensor
    tangent: np.ndarray | torch.Tensor
    twist_rad: np.ndarray | torch.Tensor


class Rod3DSim:
    """Batched 3D discrete rod, both ends held by grippers (see the module docstring).

    rest_lengths_m: (S,) or (B, S) physical edge rest lengths; params: `Rod3DParams`; table_z_m: the table top
    (None: no table); clamped_end: False frees the last end (cantilever); twist: include the quasi-static twist;
    contact_stiffness_n_m: the table's penalty; final_iterations: Newton steps after a quasi-static tick;
    backend: "torch" (float64 tensors, differentiable in the parameters) or "numpy" (the same arithmetic, ~3× faster
    for the predictor's small batches; states are numpy arrays then).
    """

    def __init__(self, rest_lengths_m, params: Rod3DParams, batch: int, substeps: int = 8, table_z_m: float | None = 0.0,
                 clamped_end: bool = True, twist: bool = True, v_eps_m_s: float = 1e-3, gravity_m_s2: float = G_M_S2,
                 contact_stiffness_n_m: float = 1e3, final_iterations: int = 1, backend: str = "torch"):
        if backend not in ("torch", "numpy"):
            raise ValueError(f"backend must be 'torch' or 'numpy', got {backend!r}")
        self.xp = _TorchOps if backend == "torch" else _NumpyOps
        B = int(batch)
        rest = self.xp.asarray(rest_lengths_m)
        self._shared_rest = rest.ndim == 1  # every rod of the batch the same: the constant matrices are built once
        rest = self.xp.lib.broadcast_to(rest, (B, rest.shape[0])) if rest.ndim == 1 else rest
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
        n = self.n
        # flat indices of the 3×3 blocks (i, i) and (i, i±1) in the (3n × 3n) matrix, for the axial stiffness
        bi, bj = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        node = np.arange(n)[:, None, None]
        self._idx_diag = ((3 * node + bi) * 3 * n + 3 * node + bj).ravel()
        up = np.arange(n - 1)[:, None, None]
        self._idx_up = ((3 * up + bi) * 3 * n + 3 * (up + 1) + bj).ravel()
        self._idx_low = ((3 * (up + 1) + bi) * 3 * n + 3 * up + bj).ravel()
        # the same blocks restricted to the free rows (the only rows a step solves for): (mask, flat index in (3F × 3n))
        S = self.S
        f0, f1 = 6, 3 * (S + 1 if clamped_end else S + 2)
        self._free_rows = []
        for rows, cols in (((3 * node + bi), (3 * node + bj)), ((3 * up + bi), (3 * (up + 1) + bj)),
                           ((3 * (up + 1) + bi), (3 * up + bj))):
            rows, cols = np.broadcast_to(rows, cols.shape).ravel(), cols.ravel()
            keep = (rows >= f0) & (rows < f1)
            self._free_rows.append((keep, (rows[keep] - f0) * 3 * n + cols[keep]))
        # ... and in the banded layout of the free-free block (numpy solve: LAPACK gbsv's rows 2bw + i − j) and, for the
        # free rows' coupling to prescribed columns, (row, col) lists: (entries within FF, their flat band index,
        # entries FP, their rows, their cols) per block set
        nf, bw = f1 - f0, _BANDWIDTH
        self._band_maps = []
        for rows, cols in (((3 * node + bi), (3 * node + bj)), ((3 * up + bi), (3 * (up + 1) + bj)),
                           ((3 * (up + 1) + bi), (3 * up + bj))):
            rows, cols = np.broadcast_to(rows, cols.shape).ravel() - f0, cols.ravel() - f0
            free_r = (rows >= 0) & (rows < nf)
            ff = free_r & (cols >= 0) & (cols < nf)
            fp = free_r & ~ff
            self._band_maps.append((np.flatnonzero(ff), (2 * bw + rows[ff] - cols[ff]) * nf + cols[ff],
                                    np.flatnonzero(fp), rows[fp], cols[fp] + f0))
        if backend == "torch":
            self._idx_diag, self._idx_up, self._idx_low = (torch.as_tensor(i) for i in (self._idx_diag, self._idx_up, self._idx_low))
            self._free_rows = [(torch.as_tensor(k), torch.as_tensor(i)) for k, i in self._free_rows]
        self.set_params(params)

    # ------------------------------------------------------------------------------------------------ set-up
    def set_params(self, params: Rod3DParams) -> None:
        """(Re)build the parameter-dependent matrices (cheap; keeps autograd links to tensor parameters)."""
        xp, B, S, n = self.xp, self.B, self.S, self.n
        self.params = params
        self.EI, self.GJ = xp.batch(params.bending_stiffness_nm2, B), xp.batch(params.torsional_stiffness_nm2, B)
        self.EA, self.rhoA = xp.batch(params.axial_stiffness_n, B), xp.batch(params.mass_per_length_kg_m, B)
        self.mu, self.c_k, self.c_m = xp.batch(params.friction, B), xp.batch(params.damping_s, B), xp.batch(params.drag_1_s, B)
        self.radius = float(params.radius_m)
        # One rod's bending matrices for all when the rods are alike (numpy, shared rest lengths, scalar EI): the same
        # numbers, B times less work (the predictor's 15 rollouts of one rod).
        alike = xp is _NumpyOps and self._shared_rest and np.ndim(params.bending_stiffness_nm2) == 0
        Bk = 1 if alike else B
        l = self.rest[:Bk]  # (Bk, S)
        lp = xp.cat([l[:, :1], l, l[:, -1:]], 1)  # (B, n-1) padded edge lengths (ghost edges as their neighbours)
        # bending: w_i = e_i/l_i - e_{i-1}/l_{i-1} at inner nodes i = 1..n-2 (rows), E = EI Σ w_i² c_i
        la, lb = lp[:, :-1], lp[:, 1:]
        wgt = 1.0 / (la + lb)
        last = 1.0 / la[:, -1:] if self.clamped_end else 0.0 * la[:, -1:]  # a free end: no bending at its ghost
        wgt = xp.cat([1.0 / lb[:, :1], wgt[:, 1:-1], last], 1)  # clamp vertices: physical half-cell only
        r = np.arange(n - 2)
        D = xp.zeros(Bk, n - 2, n)
        D[:, r, r] = 1.0 / la
        D[:, r, r + 1] = -(1.0 / la + 1.0 / lb)
        D[:, r, r + 2] = 1.0 / lb
        K0 = 2.0 * xp.lib.einsum("bri,br,brj->bij", D, wgt, D)  # (Bk, n, n), × EI
        self.Kb = self.EI[:Bk, None, None] * K0  # per coordinate
        self.Kb3 = xp.lib.einsum("bij,kl->bikjl", self.Kb, xp.asarray(np.eye(3))).reshape(Bk, 3 * n, 3 * n)
        if alike:  # read-only views: every use below makes new arrays
            self.Kb, self.Kb3 = np.broadcast_to(self.Kb, (B, n, n)), np.broadcast_to(self.Kb3, (B, 3 * n, 3 * n))
        l = self.rest
        half = 0.5 * l * self.rhoA[:, None]
        self.mass = xp.pad_nodes(half, 1, 2) + xp.pad_nodes(half, 2, 1)  # (B, n), 0 at the ghosts
        # free nodes: 2..S (clamped end) or 2..S+1 (free end); prescribed: ghost0, node0 (+ node S, ghost1)
        self.free = slice(2, S + 1) if self.clamped_end else slice(2, S + 2)
        self._prescribed = np.array([0, 1, n - 2, n - 1] if self.clamped_end else [0, 1])
        zero = 0.0 * self.mass
        self._gravity = xp.stack([zero, zero, -self.g * self.mass], -1)

    def boundary(self, grip, tangent):
        """Positions of ghost_0, node 0, node S, ghost_1 (B, 4, 3) for grip positions and clamp tangents (B, 2, 3)."""
        lg0, lg1 = self.rest[:, :1], self.rest[:, -1:]
        return self.xp.stack([grip[:, 0] - lg0 * tangent[:, 0], grip[:, 0], grip[:, 1], grip[:, 1] + lg1 * tangent[:, 1]], 1)

    # ------------------------------------------------------------------------------------------------ forces
    def _axial(self, x, free_rows: bool | str = False):
        """Axial force (B, n, 3) and tangent stiffness (B, 3n, 3n) of the physical edges; free_rows: only the stiffness
        rows of the free nodes (B, 3F, 3n), all a step needs; "band": those rows as the free-free band and the few
        entries coupling free rows to prescribed columns (the numpy step's banded solve)."""
        xp, B, n, S = self.xp, self.B, self.n, self.S
        d = x[:, 2:S + 2] - x[:, 1:S + 1]
        ln = xp.norm(d)
        t = d / ln
        k = (self.EA[:, None] / self.rest)[..., None]  # (B, S, 1)
        tension = k * (ln - self.rest[..., None])  # (B, S, 1), > 0 stretched
        fa = tension * t  # on node a (pulled toward b); -fa on node b
        f = xp.pad_nodes(fa, 1, 2) - xp.pad_nodes(fa, 2, 1)
        tt = t[..., :, None] * t[..., None, :]
        g = (xp.clamp_min(tension, 0.0) / ln)[..., None]  # geometric stiffness of edges in tension
        blk = (k[..., None] - g) * tt + g * xp.asarray(np.eye(3))  # (B, S, 3, 3); edge e joins nodes e+1, e+2
        diag = xp.pad_nodes(blk, 1, 2) + xp.pad_nodes(blk, 2, 1)  # (B, n, 3, 3)
        off = xp.pad_nodes(-blk, 1, 1)  # (B, n-1, 3, 3): block (i, i+1)
        if free_rows == "band":  # numpy: the FF band (B, 3bw+1, 3F) and the FP entries' (values, rows, cols)
            nf = 3 * (self.free.stop - self.free.start)
            band = np.zeros((B, (3 * _BANDWIDTH + 1) * nf))
            fp = []
            for blocks, (ff, pos, fpi, rows, cols) in zip((diag, off, off), self._band_maps):
                flat = blocks.reshape(B, -1)
                band[:, pos] = flat[:, ff]
                fp.append((flat[:, fpi], rows, cols))
            return f, (band.reshape(B, 3 * _BANDWIDTH + 1, nf), fp)
        if free_rows:
            (kd, idd), (ku, iu), (kl, il) = self._free_rows
            nf = 3 * (self.free.stop - self.free.start)
            K = xp.zeros(B, nf * 3 * n)
            K[:, idd] = diag.reshape(B, -1)[:, kd]
            K[:, iu] = off.reshape(B, -1)[:, ku]
            K[:, il] = off.reshape(B, -1)[:, kl]
            return f, K.reshape(B, nf, 3 * n)
        K = xp.zeros(B, 9 * n * n)
        K[:, self._idx_diag] = diag.reshape(B, -1)
        K[:, self._idx_up] = off.reshape(B, -1)
        K[:, self._idx_low] = off.reshape(B, -1)
        return f, K.reshape(B, 3 * n, 3 * n)

    # ------------------------------------------------------------------------------------------------ stepping
    def step(self, state: RodState, twist_u, dt_s: float, inertia: bool = True) -> RodState:
        """Advance the batch by dt_s under constant gripper twists twist_u (B, 12) = [v0, ω0, v1, ω1] (table frame,
        TCP points); returns the new state. inertia=False: quasi-static (Newton steps of the statics, see the module
        docstring)."""
        xp, B, n = self.xp, self.B, self.n
        ht = dt_s / self.substeps
        u = xp.asarray(twist_u).reshape(B, 2, 6)
        v_lin, w = u[..., :3], u[..., 3:]
        x, v, grip, phi = state.x, state.v, state.grip_m, state.twist_rad
        tan = xp.asarray(state.tangent)
        f0, f1 = 3 * self.free.start, 3 * self.free.stop
        P = self._prescribed
        m3 = xp.repeat3(self.mass)
        ms = 1.0 if inertia else 0.0
        A0F = (self.Kb3[:, f0:f1] * (1.0 + self.c_k / ht)[:, None, None]) if inertia else self.Kb3[:, f0:f1]
        banded = xp is _NumpyOps  # numpy: banded LU (+ Sherman–Morrison for the rank-one twist term)
        if banded:
            nf, bw = f1 - f0, _BANDWIDTH
            bi, bj = _band_index(nf, bw)
            ab0 = np.zeros((B, 3 * bw + 1, nf))
            ab0[:, 2 * bw + bi - bj, bj] = A0F[:, bi, f0 + bj]
        diag0 = ms * m3 / ht**2 + (self.c_m[:, None] * m3 / ht if inertia else 0.0 * m3)
        zc = None if self.table_z is None else self.table_z + self.radius
        if zc is not None:
            active = xp.to_float(x[..., 2] <= zc + 1e-4)
            floor = xp.asarray([-math.inf, -math.inf, zc])
        kt = self.GJ / self.rest.sum(1)
        sign = xp.asarray([-1.0, 1.0])
        extra = 0 if inertia else self.final_iterations
        for k in range(self.substeps + extra):
            if k == self.substeps:  # quasi-static: Newton iterations with the grippers at their end poses
                v_lin, w = 0.0 * v_lin, 0.0 * w
            grip = grip + ht * v_lin
            tan = rotate(tan, ht * w)
            dxP = xp.zeros(B, n, 3)
            dxP[:, P] = self.boundary(grip, tan)[:, :len(P)] - x[:, P]
            dxP = dxP.reshape(B, -1)
            f_ax, Ka = self._axial(x, free_rows="band" if banded else True)
            force = f_ax + self._gravity - self.Kb @ x
            if not banded:
                AF = A0F + Ka  # the free rows of the system matrix (B, 3F, 3n)
            if self.twist:  # E_t = GJ Φ²/(2L), Φ linearised: Φ + roll + ∇Φ·Δx, implicit (rank-one stiffness)
                gphi = holonomy_gradient(x)
                roll = ht * (xp.lib.sum(w * tan, -1) * sign).sum(-1)
                force = force - (kt * (phi + roll))[:, None, None] * gphi
                gf = gphi.reshape(B, -1)  # its stiffness kt·gf gfᵀ stays a rank-one term for the solve
            rhs = force.reshape(B, -1) + ms * m3 * v.reshape(B, -1) / ht
            diag = diag0
            if zc is not None:  # friction (lagged implicit) on x, y and the unilateral penalty on z of pressed nodes
                speed = xp.norm(v[..., :2])[..., 0]
                c_f = active * self.mu[:, None] * self.g * self.mass / xp.clamp_min(speed, self.v_eps)
                kz = active * self.k_contact
                diag = diag + xp.stack([c_f / ht, c_f / ht, kz], -1).reshape(B, -1)
                rhs = rhs + xp.stack([0.0 * kz, 0.0 * kz, kz * (zc - x[..., 2])], -1).reshape(B, -1)
            if banded:  # bending and axial couple nodes ≤ 2 apart: the free-free block is banded
                band, fp = Ka
                ab = ab0 + band
                ab[:, 2 * bw] += diag[:, f0:f1]
                b = rhs[:, f0:f1] - (A0F @ dxP[..., None])[..., 0]
                bT = b.T  # a view: the axial entries coupling free rows to the prescribed nodes' displacements
                for vals, rows, cols in fp:
                    np.add.at(bT, rows, -(vals * dxP[:, cols]).T)
                if self.twist:
                    gF = gf[:, f0:f1]
                    b = b - (kt * (gf * dxP).sum(1))[:, None] * gF
                    dxF = _solve_band_rank1(ab, kt, gF, b, bw)
                else:
                    dxF = _solve_band(ab, b, bw)
            else:
                AFF = xp.add_diagonal(AF[:, :, f0:f1], diag[:, f0:f1])
                b = rhs[:, f0:f1] - (AF @ dxP[..., None])[..., 0]
                if self.twist:  # (torch) the rank-one twist stiffness, dense
                    gF = gf[:, f0:f1]
                    b = b - (kt * (gf * dxP).sum(1))[:, None] * gF
                    dxF = xp.solve_rank1(AFF, kt, gF, b, _BANDWIDTH)
                else:
                    dxF = xp.solve(AFF, b)
            dx = xp.cat([dxP[:, :f0], dxF, dxP[:, f1:]], 1).reshape(B, n, 3)
            x_new = x + dx
            if not self.clamped_end:  # the decoupled ghost follows the free end's last edge
                x_new = xp.cat([x_new[:, :-1], (2 * x_new[:, -2] - x_new[:, -3])[:, None]], 1)
            if zc is not None:
                active = xp.to_float(x_new[..., 2] <= zc)  # pressed onto (or below) the plane; lifted: released
                x_new = xp.maximum(x_new, floor)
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
    markers whose end tangents are the clamps'), with the grip points as its ends, and one tick of `Rod3DSim` (numpy
    backend) is simulated under the twist, at the fiber file's nominal material. Modes: quasi-static (default,
    ``inertia=False``: the equilibrium follows the grippers), ``dynamic=True`` (with inertia, from rest), and
    ``dynamic=True, velocity_from_history=True`` (m = 1: the rod starts with the keypoints' velocity over the last
    tick, linear between markers). Against the two-arm rig the last is the most accurate (`coiler bench rod3d
    --rig-ticks`). The Jacobian is by forward differences, all 12 + 2 rollouts in one batch.
    Written-down assumptions:
    - grasp: at the first call after `reset()` the fiber's end tangents (second-order estimate from the first/last
      three keypoints) are stored in each tool's frame; afterwards each tool holds its tangent rigidly (the rig clamps
      both ends). The twist at that first call is zero (the rig resets the fiber untwisted); later twist is the total
      twist between the tools' material frames relative to it, in (−π, π].
    - rest lengths are the rebuilt curve's own segment lengths (the rod starts unstretched; irregular marker spacing
      passes through), mass ρA per length.
    - the rebuilt rod is not exactly in equilibrium (the keypoints are noisy and the model is not the plant), so the
      motion from rest under zero twist is subtracted: the prediction is the motion the twist (and, with
      velocity_from_history, the fiber's own velocity) causes. Markers 0 and N−1 then move exactly with the TCPs.
    - table contact: the plane z = table_z_m (nodes below it, from noise, are lifted onto it), normal force = weight.
    """

    d = 3
    n_u = 12

    def __init__(self, fiber: FiberConfig, dt_s: float = 0.1, sub: int = 2, substeps: int = 6, table_contact: bool = True,
                 table_z_m: float = 0.0, twist: bool = True, dynamic: bool = False, velocity_from_history: bool = False,
                 fd_step: np.ndarray | None = None, params: Rod3DParams | None = None) -> None:
        if velocity_from_history and not dynamic:
            raise ValueError("Rod3DPredictor: velocity_from_history needs dynamic=True (the quasi-static rod has no velocity)")
        self.fiber = fiber
        self.params = params or Rod3DParams.from_config(fiber)
        self.dt_s = float(dt_s)
        self.sub = int(sub)
        self.substeps = int(substeps)
        self.table_z = float(table_z_m) if table_contact else None
        self.twist = bool(twist)
        self.dynamic = bool(dynamic)
        self.velocity_from_history = bool(velocity_from_history)
        self.m = 1 if velocity_from_history else 0
        self.max_history_speed_m_s = 1.0  # keypoint speeds above this (re-acquired markers, jumps) are scaled down to it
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
        R = [quat_matrix(np.asarray(p.quaternion_xyzw, float) / np.linalg.norm(p.quaternion_xyzw)) for p in poses]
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
        v0 = np.zeros_like(x)
        if self.velocity_from_history and h.ndim == 3 and len(h) >= 2:
            # the perceived marker velocities over the last tick, linear between markers; row 0 (the drift) at rest
            vm = (h[-1] - h[-2]) / self.dt_s
            speed = np.linalg.norm(vm, axis=1, keepdims=True)
            vm = vm * np.minimum(1.0, self.max_history_speed_m_s / np.maximum(speed, 1e-12))  # a perception jump is no motion
            frac = np.arange(self.sub) / self.sub
            vn = np.concatenate([vm[:-1, None] * (1.0 - frac[None, :, None]) + vm[1:, None] * frac[None, :, None]], 0)
            v0[1:-1] = np.vstack([vn.reshape(-1, 3), vm[-1:]])
        sim = Rod3DSim(rest, self.params, B, substeps=self.substeps, table_z_m=self.table_z, twist=self.twist,
                       backend="numpy")
        xb = np.broadcast_to(x, (B, *x.shape)).copy()
        vb = np.broadcast_to(v0, (B, *x.shape)).copy()
        vb[0] = 0.0
        state = RodState(x=xb, v=vb, grip_m=np.broadcast_to(x[[1, -2]], (B, 2, 3)).copy(),
                         tangent=np.broadcast_to(tan, (B, 2, 3)).copy(), twist_rad=np.full(B, phi))
        out = sim.step(state, controls, self.dt_s, inertia=self.dynamic)
        idx = 1 + self.sub * np.arange(self.N)
        vel = (out.x[:, idx] - xb[:, idx]) / self.dt_s
        return vel[1:] - vel[0]
