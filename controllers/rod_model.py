"""The planar elastic rod model and the "pure physical" predictor built on it (no learning).

`PlanarRodSim` — a discrete elastic rod on a table, batched over B fibers, all SI. It is the model inside the
`pure_physical` controller (`PhysicalRodPredictor` below) and the generator behind the synthetic predictor data
(`coiler.predictor.synthetic`); it is a different model from the PyBullet plant (`sim_rig.fiber`).

- The centreline is a chain of ``S = (n_markers-1)·sub`` segments of rest length h = L/S, node masses
  ρA·h. Markers sit on every ``sub``-th node (equal arc length).
- Bending: the discrete energy E_b = EI/(2h³) · Σ |x_{i-1} − 2x_i + x_{i+1}|², which equals
  EI/(2h)·Σ 2(1−cos φ_i) ≈ Σ EI φ_i²/(2h) for an inextensible chain (φ_i the turning angle) and is
  *linear* in the positions, so an implicit-Euler step is one linear solve. A ghost node before the
  clip (along +x) clamps the clip tangent; a ghost node beyond the gripper, along the gripper's yaw,
  makes the gripper hold the end tangent (so wz bends the fiber).
- Inextensibility: stiff axial springs (k_a = 1e4·EI/h³), linearised about the current segment directions,
  inside the implicit solve (without them the bending-only solve shortens curved parts and the projection
  then buckles the chain into zigzags), then the segment lengths are projected back to h (position-based
  red–black Gauss–Seidel, mass weighted, boundary nodes immovable); velocities are re-derived from the
  projected positions. 10 substeps per 0.1 s tick; measured strain < 2e-4.
- Table friction: regularised Coulomb, lagged-implicit: a per-node viscous coefficient
  μ·g·m_i / max(|v_i|, v_eps), so a node below v_eps practically sticks and a moving node feels μ·m·g.
- Material damping: stiffness-proportional (Rayleigh) damping c_K·K with c_K = damping_ratio·2e-3 s.
- Inertia is kept (ρA·h masses) though it is tiny: at 10 Hz a 1 mm fiber on a table is quasi-static,
  its shape set by bending against friction.

`PhysicalRodPredictor` — a `coiler.core.interfaces.Predictor`: the perceived keypoints are densified into a rod (3
nodes per marker interval, inextensible, nominal material of the fiber config), laid at rest, and simulated for one
tick under the twist. The Jacobian w.r.t. the twist is by forward differences, all n_u + 1 rollouts in one batch.
Assumptions (written down because the keypoints do not carry them): the clip holds the fiber along +x at the first
keypoint; the gripper yaw is the direction of the last keypoint interval; the rod starts each prediction at rest
(the fiber is quasi-static at 10 Hz). The densified rod is not exactly in equilibrium (the keypoint polyline has
corners), so the motion it makes under zero twist is subtracted: the prediction is the motion caused by the twist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coiler.core.constants import G_M_S2
from coiler.core.schemas import FiberConfig


@dataclass(frozen=True)
class RodFiber:
    """Physical parameters of one rod (SI): length, bending stiffness EI, mass per length, table friction μ, damping."""

    length_m: float
    bending_stiffness_nm2: float
    mass_per_length_kg_m: float
    friction: float
    damping_ratio: float
    n_markers: int = 13

    @staticmethod
    def from_config(cfg: FiberConfig, stiffness_scale: float = 1.0, friction: float | None = None,
                    damping_scale: float = 1.0, length_m: float | None = None) -> RodFiber:
        """The fiber of a `FiberConfig`, optionally with scaled stiffness / other friction / length."""
        return RodFiber(
            length_m=float(length_m if length_m is not None else cfg.length_m),
            bending_stiffness_nm2=cfg.bending_stiffness_nm2 * stiffness_scale,
            mass_per_length_kg_m=cfg.mass_per_length_kg_m,
            friction=float(cfg.friction if friction is None else friction),
            damping_ratio=cfg.damping_ratio * damping_scale,
            n_markers=cfg.n_markers,
        )

    def as_dict(self) -> dict:
        return {
            "length_m": self.length_m,
            "bending_stiffness_nm2": self.bending_stiffness_nm2,
            "mass_per_length_kg_m": self.mass_per_length_kg_m,
            "friction": self.friction,
            "damping_ratio": self.damping_ratio,
            "n_markers": self.n_markers,
        }



class PlanarRodSim:
    """Batched implicit planar rod (B fibers of identical length and node count, per-fiber EI, μ, damping).

    Node layout per fiber: [ghost_clip, 0, 1, ..., S, ghost_gripper]; prescribed: ghost_clip, 0, S, ghost.
    """

    def __init__(self, fibers: list[RodFiber], sub: int = 3, substeps: int = 10, projection_iters: int = 4,
                 v_eps_m_s: float = 1e-3):
        lengths = {round(f.length_m, 12) for f in fibers}
        markers = {f.n_markers for f in fibers}
        if len(lengths) != 1 or len(markers) != 1:
            raise ValueError("a batch must share length and marker count")
        self.fibers = fibers
        self.B = len(fibers)
        self.L = fibers[0].length_m
        self.n_markers = fibers[0].n_markers
        self.sub = sub
        self.S = (self.n_markers - 1) * sub
        self.h = self.L / self.S
        self.n_nodes = self.S + 3
        self.substeps = substeps
        self.projection_iters = projection_iters
        self.v_eps = v_eps_m_s
        self.EI = np.array([f.bending_stiffness_nm2 for f in fibers])
        self.mass = np.array([f.mass_per_length_kg_m for f in fibers]) * self.h  # (B,)
        self.mu = np.array([f.friction for f in fibers])
        self.c_k = np.array([f.damping_ratio for f in fibers]) * 2e-3
        # Bending matrix D^T D for triples (j-1, j, j+1), j = 1..n_nodes-2 (in the padded indexing).
        n = self.n_nodes
        D = np.zeros((n - 2, n))
        for r in range(n - 2):
            D[r, r:r + 3] = (1.0, -2.0, 1.0)
        self.K0 = D.T @ D  # (n, n), multiply by EI/h^3
        self.prescribed = np.array([0, 1, n - 2, n - 1])
        self.free = np.arange(2, n - 2)
        self.marker_index = 1 + np.arange(self.n_markers) * sub

    def boundary_positions(self, pose: np.ndarray) -> np.ndarray:
        """Positions of the 4 prescribed nodes (B, 4, 2) for gripper poses (B, 3)."""
        B, h = self.B, self.h
        out = np.zeros((B, 4, 2))
        out[:, 0] = (-h, 0.0)
        out[:, 2] = pose[:, :2]
        out[:, 3] = pose[:, :2] + h * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], 1)
        return out

    def padded_nodes(self, centreline_m: np.ndarray, gripper_yaw_rad: float) -> np.ndarray:
        """Padded node positions (n_nodes, 2) for a centreline of S + 1 nodes (S + 1, 2) m, clip first: the clip ghost
        one segment behind the clip node along −x, the gripper ghost one segment beyond the end along the gripper yaw."""
        pts = np.asarray(centreline_m, float)
        x = np.zeros((self.n_nodes, 2))
        x[1:-1] = pts
        x[0] = pts[0] - np.array([self.h, 0.0])
        x[-1] = pts[-1] + self.h * np.array([math.cos(gripper_yaw_rad), math.sin(gripper_yaw_rad)])
        return x

    def project(self, x: np.ndarray) -> None:
        """In-place inextensibility projection of the physical segments (node 1..S+1 in padded indexing) of x (B, n, 2)."""
        h = self.h
        first, last = 1, self.n_nodes - 2  # clip node and gripper node (immovable)
        for _ in range(self.projection_iters):
            for parity in (0, 1):
                i = np.arange(first + parity, last, 2)  # segment (i, i+1)
                a, b = x[:, i], x[:, i + 1]
                d = b - a
                ln = np.linalg.norm(d, axis=-1, keepdims=True)
                corr = (ln - h) / np.maximum(ln, 1e-12) * d
                wa = np.where(i == first, 0.0, 1.0)[None, :, None]
                wb = np.where(i + 1 == last, 0.0, 1.0)[None, :, None]
                wsum = np.maximum(wa + wb, 1e-12)
                x[:, i] += wa / wsum * corr
                x[:, i + 1] -= wb / wsum * corr

    def step(self, x: np.ndarray, v: np.ndarray, pose: np.ndarray, twist: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by dt under a constant twist (B, 3); returns new (x, v, pose).

        Each substep is one linearly-implicit Euler step of the 2n×2n system
        (M + h_t·C + h_t²·(K_bend + K_axial)) v⁺ = M v + h_t f(x), with K_axial the tangent stiffness of
        stiff axial springs (k_a = 1e4·EI/h³) linearised about the current segment directions, the
        prescribed nodes moved to the right-hand side, followed by the inextensibility projection.
        """
        ht = dt / self.substeps
        B, n, h = self.B, self.n_nodes, self.h
        F, P = self.free, self.prescribed
        F2 = (2 * F[:, None] + np.arange(2)[None]).ravel()
        P2 = (2 * P[:, None] + np.arange(2)[None]).ravel()
        kb = (self.EI / h**3)[:, None, None] * self.K0[None]  # (B, n, n) per coordinate
        Kb2 = np.einsum("bij,kl->bikjl", kb, np.eye(2)).reshape(B, 2 * n, 2 * n)
        ka = (1e4 * self.EI / h**3)  # (B,)
        seg_a = np.arange(1, n - 2)  # physical segments (a, a+1)
        mass2 = np.repeat(self.mass[:, None], 2 * len(F), axis=1)
        for _ in range(self.substeps):
            pose = pose + ht * twist
            xb_new = self.boundary_positions(pose)
            vP = ((xb_new - x[:, P]) / ht).reshape(B, -1)  # (B, 8)
            d = x[:, seg_a + 1] - x[:, seg_a]
            ln = np.linalg.norm(d, axis=-1, keepdims=True)
            t = d / np.maximum(ln, 1e-12)
            tt = ka[:, None, None, None] * t[..., :, None] * t[..., None, :]  # (B, S, 2, 2)
            Ka = np.zeros((B, n, n, 2, 2))
            ia, ib = seg_a, seg_a + 1
            Ka[:, ia, ia] += tt
            Ka[:, ib, ib] += tt
            Ka[:, ia, ib] -= tt
            Ka[:, ib, ia] -= tt
            Ka = Ka.transpose(0, 1, 3, 2, 4).reshape(B, 2 * n, 2 * n)
            f_ax = np.zeros((B, n, 2))
            fa = ka[:, None, None] * (ln - h) * t  # pulls a toward b when stretched
            np.add.at(f_ax, (slice(None), ia), fa)
            np.add.at(f_ax, (slice(None), ib), -fa)
            force = (-np.einsum("bij,bjk->bik", kb, x) + f_ax).reshape(B, -1)
            speed = np.linalg.norm(v[:, F], axis=-1)
            c_fric = self.mu[:, None] * G_M_S2 * self.mass[:, None] / np.maximum(speed, self.v_eps)  # (B, nF)
            Kt = Kb2 + Ka
            A = (ht * ht) * Kt + (self.c_k[:, None, None] * ht) * Kb2
            AFF = A[:, F2][:, :, F2]
            idx = np.arange(len(F2))
            AFF[:, idx, idx] += mass2 + ht * np.repeat(c_fric, 2, axis=1)
            rhs = mass2 * v[:, F].reshape(B, -1) + ht * force[:, F2]
            rhs -= np.einsum("bij,bj->bi", A[:, F2][:, :, P2], vP)
            vF = np.linalg.solve(AFF, rhs[..., None])[..., 0].reshape(B, len(F), 2)
            x_new = x.copy()
            x_new[:, F] = x[:, F] + ht * vF
            x_new[:, P] = xb_new
            self.project(x_new)
            v = (x_new - x) / ht
            x = x_new
        return x, v, pose


class PhysicalRodPredictor:
    """history (m+1, N, 2) m → velocities (N, 2) m/s under control (3,) (vx, vy, ωz); see the module docstring."""

    m = 1

    def __init__(self, fiber: FiberConfig, dt_s: float = 0.1, sub: int = 3, substeps: int = 10, fd_step: np.ndarray | None = None) -> None:
        self.fiber = RodFiber.from_config(fiber)
        self.dt_s = dt_s
        self.n_u = 3
        self.fd_step = np.array([2e-3, 2e-3, 2e-2]) if fd_step is None else np.asarray(fd_step, float)
        self._sims = {B: PlanarRodSim([self.fiber] * B, sub=sub, substeps=substeps) for B in (2, self.n_u + 2)}
        self.N = fiber.n_markers

    def _state(self, keypoints: np.ndarray, sim: PlanarRodSim) -> tuple[np.ndarray, np.ndarray]:
        kp = np.asarray(keypoints, float)[:, :2]
        seg = np.linalg.norm(np.diff(kp, axis=0), axis=1)
        s_kp = np.concatenate([[0.0], np.cumsum(seg)])
        s_kp *= sim.L / max(s_kp[-1], 1e-9)  # perceived polyline rescaled to the fiber length
        s = np.linspace(0.0, sim.L, sim.S + 1)
        pts = np.stack([np.interp(s, s_kp, kp[:, 0]), np.interp(s, s_kp, kp[:, 1])], axis=1)
        d = kp[-1] - kp[-2]
        yaw = math.atan2(d[1], d[0])
        x = sim.padded_nodes(pts, yaw)
        pose = np.array([pts[-1, 0], pts[-1, 1], yaw])
        xb = np.repeat(x[None], sim.B, axis=0)
        sim.project(xb)
        return xb, np.repeat(pose[None], sim.B, axis=0)

    def _rollout(self, keypoints: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Marker velocities (B, N, 2) for each control row, minus those under zero twist."""
        controls = np.vstack([np.zeros(3), controls])
        sim = self._sims[len(controls)]
        x, pose = self._state(keypoints, sim)
        x1, _, _ = sim.step(x, np.zeros_like(x), pose, controls, self.dt_s)
        v = (x1[:, sim.marker_index] - x[:, sim.marker_index]) / self.dt_s
        return v[1:] - v[0]

    def predict(self, history: np.ndarray, control: np.ndarray) -> np.ndarray:
        return self._rollout(np.asarray(history)[-1], np.asarray(control, float).reshape(1, 3))[0]

    def jacobian(self, history: np.ndarray, control: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(control, float).reshape(3)
        controls = np.vstack([u, u + np.diag(self.fd_step)])
        v = self._rollout(np.asarray(history)[-1], controls).reshape(len(controls), -1)
        J = ((v[1:] - v[0]) / self.fd_step[:, None]).T
        return v[0].reshape(self.N, 2), J
