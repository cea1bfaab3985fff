"""The two-arm cell's linearised keypoint MPC: n_u = 12 (two TCP twists), CasADi builds the QP once, OSQP solves it.

Model and cost as the planar MPC (`controllers.mpc`, shared code in `controllers.condensed_qp`): X (N·3,) the keypoints,
X(k+1) = X(k) + dt·(f0 + J·(u(k) − u_ref)), states eliminated, warm-started OSQP, never raises. The QP's variables
(config ``formulation``) are by default the running sums s_k = Σ_{j≤k} u(j) (H·12; u(k) = s_k − s_{k−1}): the error at
step k+1 depends on s_k alone, so the tracking Hessian is block diagonal (12×12 blocks), the effort and rate terms
banded, and every position / rotation row below touches one step's s_k — 984 + 912 nonzeros in P and A instead of the
dense 7260 + 2328 of the controls as variables ('condensed', the former form: the same optimum, ~3× the work per ADMM
iteration).
u = [v_0, ω_0, v_1, ω_1]: arm a's TCP-point velocity v_a (m/s) and tool angular velocity ω_a (rad/s), table frame.
Per arm a the TCP position and the tool rotation (as a rotation vector relative to now) over the horizon are
    p_a(k) = p_a0 + dt Σ_{j<k} v_a(j),   θ_a(k) = dt Σ_{j<k} ω_a(j),   k = 1..H.
Constraints (every state bound relaxed, as in the planar MPC, to the best value the twist and rate bounds reach when the
current state cannot meet it — `MPCSolution.constraints_relaxed` says so — so the QP is always feasible):
- |u(k)| ≤ twist_max, |u(k) − u(k−1)| ≤ accel_max·dt;
- workspace: p_a(k) in arm a's box, its z lower bound ≥ min_height_m (above the table);
- orientation cone: the tool axis z_a (TCP frame z) within cone_half_angle_rad of its start direction s_a:
  s_aᵀz_a ≥ cos α, with z_a(k) ≈ z_a0 + θ_a(k) × z_a0, i.e. s_aᵀz_a0 + (z_a0 × s_a)ᵀθ_a(k) ≥ cos α (linearised about the
  current axis, re-linearised every tick; the neglected term is second order in the rotation over one tick);
- gripper distance: with the chord n = (p_10 − p_00)/|p_10 − p_00| now, min_distance_m ≤ nᵀ(p_1(k) − p_0(k)) ≤
  overstretch_fraction·L (a tangent half-plane like the planar overstretch bound; the lower side is conservative,
  |p_1 − p_0| ≥ nᵀ(p_1 − p_0));
- keep-out around each base: for both TCPs a and both bases b, m_abᵀ(p_a(k) − c_b) ≥ base_keepout_radius_m, m_ab the
  horizontal unit direction c_b → p_a0 (a vertical cylinder about the base axis, linearised as the planar keep-out);
- between the arms: with e the horizontal unit direction base 0 → base 1 and c their midpoint, eᵀ(p_0(k) − c) ≤ −s and
  eᵀ(p_1(k) − c) ≥ s, s = arm_separation_m: each TCP stays on its own arm's side.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from coiler.core.errors import ConfigError
from controllers import condensed_qp as qp
from controllers.config import DualMPCConfig

N_ARMS = 2
TWIST = 6  # components per arm: v (3), ω (3)
N_U = N_ARMS * TWIST
_PAIRS = ((0, 0), (0, 1), (1, 0), (1, 1))  # (arm, base) of the keep-out rows


@dataclass(frozen=True)
class DualQPParams(qp.PackedParams):
    """The per-tick numbers of the two-arm QP (same role as `controllers.mpc.QPParams`); positions table frame (m)."""

    keypoints: Any  # X0 (n_x,)
    target: Any  # X* (n_x,)
    f0: Any  # (n_x,) m/s
    jacobian: Any  # J (n_x, 12)
    u_ref: Any  # (12,)
    u_prev: Any  # (12,)
    weights: Any  # (N,)
    grippers: Any  # (3, 2) p_a0, column a
    chord_dir: Any  # n (3,) unit direction TCP 0 → TCP 1
    cone_dot: Any  # (2,) s_aᵀz_a0 now
    cone_grad: Any  # (3, 2) z_a0 × s_a, column a
    bases: Any  # (3, 2) base axis points c_b, column b
    keepout_dirs: Any  # (3, 4) m_ab for the pairs in `_PAIRS` order
    sep_dir: Any  # e (3,) horizontal unit direction base 0 → base 1
    sep_centre: Any  # c (3,) midpoint of the bases

    @staticmethod
    def shapes(N: int) -> dict[str, tuple[int, ...]]:
        n_x = 3 * N
        return {"keypoints": (n_x,), "target": (n_x,), "f0": (n_x,), "jacobian": (n_x, N_U), "u_ref": (N_U,),
                "u_prev": (N_U,), "weights": (N,), "grippers": (3, 2), "chord_dir": (3,), "cone_dot": (2,),
                "cone_grad": (3, 2), "bases": (3, 2), "keepout_dirs": (3, 4), "sep_dir": (3,), "sep_centre": (3,)}


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """v / |v|; ``fallback`` for a (near) zero v; NaN for a non-finite v (then the input check rejects the tick)."""
    if not np.isfinite(v).all():
        return np.full(3, np.nan)
    n = math.sqrt(float(v @ v))
    return v / n if n > 1e-9 else fallback


class DualArmMPC(qp.CondensedMPC):
    """The QP of the module docstring for N keypoints (3D) and the 12 controls; `solve` per tick, never raises.

    workspace_min_m / workspace_max_m: (2, 3) per-arm TCP boxes (None: the config's). Construction raises `ConfigError`
    for inconsistent sizes.
    """

    def __init__(self, config: DualMPCConfig, n_keypoints: int, fiber_length_m: float,
                 workspace_min_m: np.ndarray | None = None, workspace_max_m: np.ndarray | None = None) -> None:
        if n_keypoints < 2:
            raise ConfigError(f"dual mpc: need n_keypoints >= 2, got {n_keypoints}")
        if not fiber_length_m > 0:
            raise ConfigError(f"dual mpc: fiber_length_m must be > 0, got {fiber_length_m}")
        self.config = config
        self.N, self.d, self.n_u, self.H = n_keypoints, 3, N_U, config.horizon
        self.n_x = 3 * n_keypoints
        self.dt = config.dt_s
        self.fiber_length_m = float(fiber_length_m)
        self._init_bounds()
        lo = np.asarray(config.workspace_min_m if workspace_min_m is None else workspace_min_m, dtype=float)
        hi = np.asarray(config.workspace_max_m if workspace_max_m is None else workspace_max_m, dtype=float)
        if lo.shape != (2, 3) or hi.shape != (2, 3) or not np.all(hi > lo):
            raise ConfigError(f"dual mpc: workspace boxes must be (2, 3) with max > min, got {lo.tolist()} / {hi.tolist()}")
        lo = lo.copy()
        lo[:, 2] = np.maximum(lo[:, 2], config.min_height_m)
        if not np.all(hi > lo):
            raise ConfigError(f"dual mpc: min_height_m {config.min_height_m} m is above a workspace box's top {hi[:, 2].tolist()}")
        self.ws_lo, self.ws_hi = lo, hi
        self._build()
        self._setup_solver()

    def _per_input(self, values: list[float], name: str) -> np.ndarray:
        return per_arm(values, name)

    # --- build (once) ----------------------------------------------------------------------------------------
    def _build(self) -> None:
        N, H, dt = self.N, self.H, self.dt
        cfg = self.config
        shapes = DualQPParams.shapes(N)
        sym = DualQPParams(**{f: ca.SX.sym(f, *shape) for f, shape in shapes.items()})
        up = sym.u_prev
        sums = cfg.formulation == "sums"
        if sums:  # decision variables s_k = Σ_{j≤k} u(j); the controls are their differences
            Z = ca.SX.sym("S", N_U, H)
            U = ca.horzcat(Z[:, 0], Z[:, 1:] - Z[:, :-1])
        else:
            Z = U = ca.SX.sym("U", N_U, H)
        cost = self._horizon_cost(U, sym.keypoints, sym.target, sym.f0, sym.jacobian, sym.u_ref, up, sym.weights,
                                  sums=Z if sums else None)
        lin = [slice(TWIST * a, TWIST * a + 3) for a in range(N_ARMS)]
        ang = [slice(TWIST * a + 3, TWIST * a + 6) for a in range(N_ARMS)]
        p0 = [sym.grippers[:, a] for a in range(N_ARMS)]
        n, e, c = sym.chord_dir, sym.sep_dir, sym.sep_centre
        r_max, d_min = cfg.overstretch_fraction * self.fiber_length_m, cfg.min_distance_m
        cos_a, r_keep, sep = math.cos(cfg.cone_half_angle_rad), cfg.base_keepout_radius_m, cfg.arm_separation_m
        kdir = [sym.keepout_dirs[:, i] for i in range(len(_PAIRS))]
        base = [sym.bases[:, b] for b in range(N_ARMS)]
        cgrad = [sym.cone_grad[:, a] for a in range(N_ARMS)]

        # Rows g(z) per step k (affine in z) and the symbolic relaxed bounds next to them.
        reach_p = [qp.reachable(p0[a], up[lin[a]], self.u_max[lin[a]], self.du_max[lin[a]], H, dt) for a in range(N_ARMS)]
        reach_w = [qp.reachable(ca.SX.zeros(3), up[ang[a]], self.u_max[ang[a]], self.du_max[ang[a]], H, dt) for a in range(N_ARMS)]
        dist_lo_best = dist_hi_best = ca.dot(n, p0[1] - p0[0])
        cone_best = [ca.SX(0.0), ca.SX(0.0)]
        ko_best = [ca.dot(kdir[i], p0[a] - base[b]) for i, (a, b) in enumerate(_PAIRS)]
        sep_best = [ca.dot(e, p0[0] - c), ca.dot(e, p0[1] - c)]  # arm 0: smallest reachable, arm 1: largest
        p = list(p0)
        th = [ca.SX.zeros(3), ca.SX.zeros(3)]
        g, lbg, ubg, relaxed = [], [], [], []

        def row(expr: Any, lo: Any, hi: Any, lo_cfg: float | None = None, hi_cfg: float | None = None) -> None:
            g.append(expr)
            lbg.append(lo)
            ubg.append(hi)
            if lo_cfg is not None:
                relaxed.append(lo < lo_cfg)
            if hi_cfg is not None:
                relaxed.append(hi > hi_cfg)

        in_rows, in_lo, in_hi, _ = self._input_rows(U, up)
        row(in_rows, in_lo, in_hi)
        for k in range(H):
            rp = [next(it) for it in reach_p]  # (v_lo, v_hi, p_lo, p_hi) per arm
            rw = [next(it) for it in reach_w]
            for a in range(N_ARMS):
                if sums:  # p_a(k+1) = p_a0 + dt·s_k: one variable per row
                    p[a], th[a] = p0[a] + dt * Z[lin[a], k], dt * Z[ang[a], k]
                else:
                    p[a] = p[a] + dt * U[lin[a], k]
                    th[a] = th[a] + dt * U[ang[a], k]
                v_lo, v_hi, p_lo, p_hi = rp[a]
                for i in range(3):
                    row(p[a][i], ca.fmin(self.ws_lo[a, i], p_hi[i] - qp.RELAX_MARGIN_M), ca.fmax(self.ws_hi[a, i], p_lo[i] + qp.RELAX_MARGIN_M),
                        self.ws_lo[a, i], self.ws_hi[a, i])
                # cone: the largest reachable (z_a0 × s_a)ᵀθ relaxes the lower bound cos α − s_aᵀz_a0
                cone_best[a] = cone_best[a] + dt * qp.highest_rate(cgrad[a], rw[a][0], rw[a][1])
                cone_lo = cos_a - sym.cone_dot[a]
                row(ca.dot(cgrad[a], th[a]), ca.fmin(cone_lo, cone_best[a] - qp.RELAX_MARGIN_RAD), ca.inf)
                relaxed.append(cone_best[a] - qp.RELAX_MARGIN_RAD < cone_lo)
            # distance along the chord: rate of p_1 − p_0 per axis within [v1_lo − v0_hi, v1_hi − v0_lo]
            dv_lo, dv_hi = rp[1][0] - rp[0][1], rp[1][1] - rp[0][0]
            dist_lo_best = dist_lo_best + dt * qp.lowest_rate(n, dv_lo, dv_hi)
            dist_hi_best = dist_hi_best + dt * qp.highest_rate(n, dv_lo, dv_hi)
            row(ca.dot(n, p[1] - p[0]), ca.fmin(d_min, dist_hi_best - qp.RELAX_MARGIN_M), ca.fmax(r_max, dist_lo_best + qp.RELAX_MARGIN_M),
                d_min, r_max)
            for i, (a, b) in enumerate(_PAIRS):
                ko_best[i] = ko_best[i] + dt * qp.highest_rate(kdir[i], rp[a][0], rp[a][1])
                row(ca.dot(kdir[i], p[a] - base[b]), ca.fmin(r_keep, ko_best[i] - qp.RELAX_MARGIN_M), ca.inf, r_keep)
            sep_best[0] = sep_best[0] + dt * qp.lowest_rate(e, rp[0][0], rp[0][1])
            sep_best[1] = sep_best[1] + dt * qp.highest_rate(e, rp[1][0], rp[1][1])
            row(ca.dot(e, p[0] - c), -ca.inf, ca.fmax(-sep, sep_best[0] + qp.RELAX_MARGIN_M), None, -sep)
            row(ca.dot(e, p[1] - c), ca.fmin(sep, sep_best[1] - qp.RELAX_MARGIN_M), ca.inf, sep)
        n_relaxed = ca.sum1(ca.vertcat(*relaxed))
        sizes = [int(np.prod(shapes[name])) for name in DualQPParams.names()]
        self._compile(sym, sizes, U, cost, ca.vertcat(*g), ca.vertcat(*lbg), ca.vertcat(*ubg), n_relaxed, ca.vec(Z))

    # --- per tick ----------------------------------------------------------------------------------------------
    def _controls(self, x: np.ndarray) -> np.ndarray:
        if self.config.formulation == "condensed":
            return super()._controls(x)
        return np.diff(x.reshape(self.H, N_U), axis=0, prepend=0.0)  # u(k) = s_k − s_{k−1}, s_{−1} = 0
    def solve(self, keypoints: np.ndarray, target: np.ndarray, f0: np.ndarray, J: np.ndarray, u_ref: np.ndarray,
              u_prev: np.ndarray, grippers_m: np.ndarray, tool_axes: np.ndarray, start_axes: np.ndarray,
              base_positions_m: np.ndarray, keypoint_weights: np.ndarray | None = None) -> qp.MPCSolution:
        """Plan from the current keypoints; never raises.

        keypoints, target: (N, 3) m (or (3N,)), table frame, arm 0's gripper first; f0: (N, 3) or (3N,) m/s; J: (3N, 12);
        u_ref: (12,) the control the model was linearised at; u_prev: (12,) the control applied last tick; grippers_m:
        (2, 3) both TCP positions now; tool_axes: (2, 3) both tool axes (TCP frame z, table frame) now; start_axes:
        (2, 3) the tool axes at the start (cone centres); base_positions_m: (2, 3) the arms' base axis points;
        keypoint_weights: (N,) ≥ 0 (default: config.keypoint_weight each).
        """
        t0 = time.perf_counter()

        def arms(_: np.ndarray) -> tuple[np.ndarray, ...]:
            return tuple(np.asarray(v, dtype=float).reshape(N_ARMS, 3) for v in (grippers_m, tool_axes, start_axes, base_positions_m))

        try:
            (X0, Xs, f, Jm, ur, up, w), (P0, Z, Zs, B) = self._model_inputs(keypoints, target, f0, J, u_ref, u_prev,
                                                                             keypoint_weights, arms)
        except qp.InvalidInput as err:
            return self._fallback(t0, qp.MPCStatus.INVALID_INPUT, u_prev, str(err))
        ex = np.eye(3)[0]
        Z = np.array([_unit(z, np.array([0.0, 0.0, -1.0])) for z in Z])
        Zs = np.array([_unit(z, np.array([0.0, 0.0, -1.0])) for z in Zs])
        horiz = np.array([1.0, 1.0, 0.0])
        kdirs = np.stack([_unit((P0[a] - B[b]) * horiz, ex) for a, b in _PAIRS], axis=1)
        numbers = DualQPParams(
            keypoints=X0, target=Xs, f0=f, jacobian=Jm, u_ref=ur, u_prev=up, weights=w, grippers=P0.T,
            chord_dir=_unit(P0[1] - P0[0], ex), cone_dot=np.einsum("ij,ij->i", Zs, Z), cone_grad=np.cross(Z, Zs).T,
            bases=B.T, keepout_dirs=kdirs, sep_dir=_unit((B[1] - B[0]) * horiz, ex), sep_centre=0.5 * (B[0] + B[1]),
        )  # fmt: skip
        if not self._pack(numbers):
            return self._fallback(t0, qp.MPCStatus.INVALID_INPUT, u_prev, "non-finite input")
        return self._run(t0, up, X0, f, ur, Jm)


def per_arm(values: list[float], name: str) -> np.ndarray:
    """A per-input list of the two-arm config as (12,): 1 value for all, 6 per twist component (both arms), or 12."""
    if len(values) == TWIST:
        return np.tile(np.asarray(values, dtype=float), N_ARMS)
    return qp.broadcast(values, N_U, name)
