"""Linearised keypoint MPC: CasADi builds the QP once, OSQP solves it every tick with updated numbers.

Model (the predictor linearised at the current history and the control u_ref, paper §4):
    X(k+1) = X(k) + dt·(f0 + J·(u(k) − u_ref)),   k = 0 … H−1,   X(0) = the measured keypoints,
X: the N keypoints stacked (N·d,) m, table frame; u: the gripper twist (n_u,), its first d entries the gripper's linear
velocity (planar: vx, vy m/s, then ωz rad/s). Cost:
    Σ_{k=1..H} (X(k) − X*)ᵀ W_k (X(k) − X*) + Σ_k u(k)ᵀ R u(k) + Σ_k Δu(k)ᵀ S Δu(k),
W = diag(per-keypoint weights ⊗ 1_d), W_H = terminal_weight · W, Δu(0) = u(0) − u_prev. Constraints:
    |u(k)| ≤ twist_max;  |Δu(k)| ≤ accel_max·dt;  workspace box on p(k) = p0 + dt Σ_{j<k} u_lin(j), k = 1..H
    (for d = 3 the z lower bound is also the gripper height above the table);
    overstretch: |p(k) − clip| ≤ fraction·L, linearised about the current direction n = (p0 − clip)/|p0 − clip|
    as the half-plane nᵀ(p(k) − clip) ≤ fraction·L (re-linearised every tick; a tangent plane of the ball, so it is
    exact along n and first-order accurate sideways over one horizon);
    yaw deviation (when the gripper yaw is given): |yaw(k) − chord(p(k))| ≤ yaw_deviation_max_rad, chord = direction
    clip → gripper, yaw(k) = yaw0 + dt Σ_{j<k} ω_z(j) (ω_z = the last entry of u), the chord linearised about p0.
    keep-out (when given): mᵀ(p(k) − centre) ≥ radius, m = (p0 − centre)/|p0 − centre| — the gripper stays outside a
    disk around the robot base, whose centre is a shoulder/wrist singularity where damped least squares lets the TCP
    height drift (measured: the TCP 6.5 mm into the table at 0.2 m from the base axis); a half-plane re-linearised
    every tick like the overstretch bound, and relaxed like it when the current state cannot satisfy it.

Choices (written down because the paper gives no MPC detail):
- **Condensed** formulation: the decision vector is the control sequence U (H·n_u); the keypoint states are eliminated
  (they are affine in U). With N·d = 26 states and only n_u = 3 inputs this is a 30-variable QP (the sparse form would
  carry 26·H more variables and as many equality rows); no bounds act on the keypoints themselves, and the gripper
  position constraints are affine in U anyway.
- **Hard state constraints with feasibility-preserving bounds** instead of slack variables: if the gripper starts outside
  the workspace box or the overstretch half-plane (or cannot brake in time), a bound at step k is relaxed to the best value
  the twist and rate bounds can reach by then (per axis, braking/accelerating at the bound from u_prev), so the QP is
  always feasible and the plan steers back as fast as allowed; `MPCSolution.constraints_relaxed` reports it. (Soft
  constraints with an exact L1 penalty were tried first: a penalty large enough to be exact made OSQP 4–10× slower.)
- CasADi differentiates the symbolic cost and constraints once (`hessian`, `jacobian`) and emits one `Function` mapping the
  tick's numbers (X0, X*, f0, J, u_ref, u_prev, weights, gripper, clip, n) to the nonzeros of P (upper triangle) and A
  and the vectors q, l, u. The sparsity pattern is fixed, so OSQP is set up once and only `update(Px, Ax, q, l, u)` runs
  per tick; OSQP warm-starts from the previous primal/dual solution.
- The applied twist is clipped to the twist and rate bounds (ADMM satisfies them only to eps). A failed, timed-out or
  invalid problem yields a safe command: u_prev decelerated towards zero within the acceleration bound.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from coiler.core.errors import ConfigError
from controllers.config import MPCConfig

_RELAX_MARGIN_M = 1e-4  # a relaxed bound sits this far beyond the reachable extreme, so the feasible set keeps an interior
_RELAX_MARGIN_RAD = 1e-3
_YAW_INACTIVE = 1e6  # yaw-deviation bound used when the caller gives no gripper yaw
_KEEPOUT_INACTIVE = -1e6  # keep-out radius used when the caller gives no keep-out disk


class MPCStatus(str, enum.Enum):
    """Outcome of one MPC solve."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved_inaccurate"  # OSQP met only its relaxed tolerances; the twist is used (clipped to the bounds)
    FAILED = "failed"  # infeasible, non-convex or iteration cap: safe decelerating command
    TIMEOUT = "timeout"  # OSQP time limit: safe decelerating command
    INVALID_INPUT = "invalid_input"  # NaN/inf or wrong shape in the inputs: safe decelerating command


@dataclass(frozen=True)
class MPCSolution:
    """The result of one tick.

    twist: (n_u,) the control to apply now; status; cost: the QP objective including its constant (NaN if not solved);
    iterations: ADMM iterations; solve_time_s: wall time of the whole `solve` call (numbers, update, OSQP);
    predicted_states: (H+1, N, d) m, the model's keypoints under the plan (X(0) first; NaN if not solved);
    controls: (H, n_u) the planned controls (the safe command repeated if not solved); constraints_relaxed: a workspace or
    overstretch bound had to be relaxed because the current state made it unreachable; message: reason for a non-solved status.
    """

    twist: np.ndarray
    status: MPCStatus
    cost: float
    iterations: int
    solve_time_s: float
    predicted_states: np.ndarray
    controls: np.ndarray
    constraints_relaxed: bool = False
    message: str = ""

    @property
    def ok(self) -> bool:
        """True if the twist comes from a (possibly inaccurate) solve rather than the safe fallback."""
        return self.status in (MPCStatus.SOLVED, MPCStatus.SOLVED_INACCURATE)


@dataclass(frozen=True)
class QPParams:
    """The numbers that change from tick to tick, by name: the input of the CasADi function that emits the QP.

    The same struct holds the symbols (at build) and the numbers (per tick); `values()` gives them in the packing order.
    N keypoints of dimension d, n_u controls, n_x = N·d; positions in the table frame (m).
    """

    keypoints: Any  # X0 (n_x,): the measured keypoints, keypoint-major
    target: Any  # X* (n_x,)
    f0: Any  # (n_x,) m/s: the model's drift at the linearisation point
    jacobian: Any  # J (n_x, n_u): keypoint velocity per unit control
    u_ref: Any  # (n_u,) the control the model was linearised at
    u_prev: Any  # (n_u,) the twist applied last tick
    weights: Any  # (N,) per-keypoint cost weights
    gripper: Any  # p0 (d,) the gripper position now
    clip: Any  # (d,) the fixed end
    stretch_dir: Any  # n (d,) unit direction clip → gripper: the overstretch half-plane's normal
    yaw_dev0: Any  # () gripper yaw − clip→gripper chord direction, now (rad)
    chord_grad: Any  # (2,) gradient of the chord direction w.r.t. the gripper's (x, y) (rad/m)
    yaw_limit: Any  # () the yaw-deviation bound (rad; huge = inactive)
    keepout_centre: Any  # (d,) centre of the keep-out disk around the robot base
    keepout_dir: Any  # m (d,) unit direction centre → gripper: the keep-out half-plane's normal
    keepout_radius: Any  # () the keep-out radius (m; hugely negative = inactive)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The fields in the packing order."""
        return tuple(f.name for f in fields(cls))

    @staticmethod
    def shapes(N: int, d: int, n_u: int) -> dict[str, tuple[int, ...]]:
        """Each field's shape (a matrix is packed column-major)."""
        n_x = N * d
        return {"keypoints": (n_x,), "target": (n_x,), "f0": (n_x,), "jacobian": (n_x, n_u), "u_ref": (n_u,),
                "u_prev": (n_u,), "weights": (N,), "gripper": (d,), "clip": (d,), "stretch_dir": (d,), "yaw_dev0": (),
                "chord_grad": (2,), "yaw_limit": (), "keepout_centre": (d,), "keepout_dir": (d,), "keepout_radius": ()}

    def values(self) -> tuple:
        """The fields' values in the packing order."""
        return tuple(getattr(self, name) for name in self.names())


def _broadcast(values: list[float], n: int, name: str) -> np.ndarray:
    if len(values) == 1:
        return np.full(n, float(values[0]))
    if len(values) != n:
        raise ConfigError(f"mpc config: field '{name}': expected 1 or {n} values (one per control input), got {len(values)}")
    return np.asarray(values, dtype=float)


class LinearizedMPC:
    """The QP of the module docstring, built once for N keypoints of dimension d and n_u controls.

    `solve(...)` per tick; never raises (statuses instead). Construction raises `ConfigError` for inconsistent sizes.
    """

    def __init__(self, config: MPCConfig, n_keypoints: int, dim: int, n_u: int, fiber_length_m: float) -> None:
        if n_keypoints < 2 or dim not in (2, 3) or n_u < dim:
            raise ConfigError(f"mpc: need n_keypoints >= 2, dim in (2, 3), n_u >= dim; got N={n_keypoints}, d={dim}, n_u={n_u}")
        if not fiber_length_m > 0:
            raise ConfigError(f"mpc: fiber_length_m must be > 0, got {fiber_length_m}")
        if len(config.workspace_min_m) != dim:
            raise ConfigError(f"mpc config: field 'workspace_min_m': expected {dim} values (one per axis), got {len(config.workspace_min_m)}")
        self.config = config
        self.N, self.d, self.n_u, self.H = n_keypoints, dim, n_u, config.horizon
        self.n_x = n_keypoints * dim
        self.dt = config.dt_s
        self.fiber_length_m = float(fiber_length_m)
        self.u_max = _broadcast(config.twist_max, n_u, "twist_max")
        self.du_max = _broadcast(config.accel_max, n_u, "accel_max") * self.dt
        self.R = _broadcast(config.effort_weight, n_u, "effort_weight")
        self.S = _broadcast(config.rate_weight, n_u, "rate_weight")
        ws_lo = np.asarray(config.workspace_min_m, dtype=float)
        if dim == 3:
            ws_lo[2] = max(ws_lo[2], config.min_height_m)
        self.ws_lo, self.ws_hi = ws_lo, np.asarray(config.workspace_max_m, dtype=float)
        self._build()
        self._setup_solver()

    # --- build (once) ----------------------------------------------------------------------------------------
    def _build(self) -> None:
        N, d, n_u, H, dt = self.N, self.d, self.n_u, self.H, self.dt
        cfg = self.config
        shapes = QPParams.shapes(N, d, n_u)
        sym = QPParams(**{f: ca.SX.sym(f, *shape) for f, shape in shapes.items()})
        X0, Xs, f0, J, u_ref, u_prev = sym.keypoints, sym.target, sym.f0, sym.jacobian, sym.u_ref, sym.u_prev
        w, p0, clip, nvec = sym.weights, sym.gripper, sym.clip, sym.stretch_dir
        dev0, gchord, yaw_lim = sym.yaw_dev0, sym.chord_grad, sym.yaw_limit
        kcen, mvec, r_keep = sym.keepout_centre, sym.keepout_dir, sym.keepout_radius
        self._param_sizes = [int(np.prod(shapes[name])) for name in QPParams.names()]  # the packing order

        U = ca.SX.sym("U", n_u, H)
        z = ca.vec(U)
        self.n_z = H * n_u
        Wdiag = ca.repmat(ca.reshape(w, 1, N), d, 1)  # (d, N): weight of coordinate j of keypoint i
        Wvec = ca.vec(Wdiag)  # (N*d,) keypoint-major, matches X = [x1, y1, x2, y2, ...]

        # Tracking cost, exactly rewritten so CasADi differentiates small shared sub-expressions instead of the 26-state
        # rollout: with a = X0 − X*, b = dt·(f0 − J u_ref), s_k = Σ_{j≤k} u(j), the error at step k+1 is
        # e = a + (k+1)·b + dt·J·s_k, so eᵀWe = aₖᵀWaₖ + 2·dt·(gₐ + (k+1)·g_b)ᵀ s_k + dt²·s_kᵀ M s_k with
        # M = JᵀWJ, gₐ = JᵀWa, g_b = JᵀWb (each computed once per evaluation: SX nodes are shared).
        a = X0 - Xs
        b = dt * (f0 - ca.mtimes(J, u_ref))
        WJ = ca.mtimes(ca.diag(Wvec), J)
        M = ca.mtimes(J.T, WJ)
        ga, gb = ca.mtimes(WJ.T, a), ca.mtimes(WJ.T, b)
        aWa, aWb, bWb = ca.dot(Wvec * a, a), ca.dot(Wvec * a, b), ca.dot(Wvec * b, b)
        cost = 0
        s = ca.SX.zeros(n_u)
        p = p0
        u_last = u_prev
        ws_rows, os_rows, yaw_rows, ko_rows = [], [], [], []
        for k in range(H):
            uk = U[:, k]
            s = s + uk
            p = p + dt * uk[:d]
            m = k + 1
            weight = cfg.terminal_weight if k == H - 1 else 1.0
            cost += weight * (aWa + 2 * m * aWb + m * m * bWb + 2 * dt * ca.dot(ga + m * gb, s) + dt * dt * ca.dot(s, ca.mtimes(M, s)))
            cost += ca.dot(ca.DM(self.R) * uk, uk)
            du = uk - u_last
            cost += ca.dot(ca.DM(self.S) * du, du)
            u_last = uk
            ws_rows.append(p)
            os_rows.append(ca.dot(nvec, p - clip))
            ko_rows.append(ca.dot(mvec, p - kcen))
            yaw_rows.append(dev0 + dt * ca.sum1(U[n_u - 1, : k + 1].T) - ca.dot(gchord, p[:2] - p0[:2]))
        cost = cfg.cost_scale * cost  # conditioning only: OSQP's absolute tolerances then match the cost's scale

        # Constraint rows g(z) with bounds; all affine in z.
        P_rows = ca.vec(U)  # twist bounds
        D_rows = ca.vec(ca.horzcat(U[:, 0] - u_prev, U[:, 1:] - U[:, :-1]))  # rate bounds
        ws = ca.vertcat(*ws_rows)  # (H*d,) gripper positions
        os_ = ca.vertcat(*os_rows)  # (H,) gripper distance from the clip along n
        g = ca.vertcat(P_rows, D_rows, ws, os_, *yaw_rows, *ko_rows)
        # Reachable extremes of the gripper position per axis (accelerating at the bound from u_prev, clipped to the twist
        # bound): the state bounds are relaxed to these when the configured ones are out of reach.
        r = cfg.overstretch_fraction * self.fiber_length_m
        u_lin = ca.DM(self.u_max[:d])
        du_lin = ca.DM(self.du_max[:d])
        p_hi, p_lo = p0, p0
        v_hi, v_lo = u_prev[:d], u_prev[:d]
        lo_rows, hi_rows, os_hi = [], [], []
        os_best = ca.dot(nvec, p0 - clip)
        ko_best = ca.dot(mvec, p0 - kcen)
        ko_lo = []
        w_hi = w_lo = u_prev[n_u - 1]
        dev_lo = dev_hi = dev0
        yaw_lo, yaw_hi = [], []
        for _ in range(H):
            # Reachable yaw-deviation extremes: yaw rate at its bound, the gripper moving to change the chord most.
            w_hi = ca.fmin(w_hi + self.du_max[n_u - 1], self.u_max[n_u - 1])
            w_lo = ca.fmax(w_lo - self.du_max[n_u - 1], -self.u_max[n_u - 1])
            v_hi2, v_lo2 = ca.fmin(v_hi + du_lin, u_lin)[:2], ca.fmax(v_lo - du_lin, -u_lin)[:2]
            dev_hi = dev_hi + dt * (w_hi - ca.sum1(ca.fmin(gchord * v_hi2, gchord * v_lo2)))
            dev_lo = dev_lo + dt * (w_lo - ca.sum1(ca.fmax(gchord * v_hi2, gchord * v_lo2)))
            yaw_lo.append(ca.fmin(-yaw_lim, dev_hi - _RELAX_MARGIN_RAD))
            yaw_hi.append(ca.fmax(yaw_lim, dev_lo + _RELAX_MARGIN_RAD))
            v_hi = ca.fmin(v_hi + du_lin, u_lin)
            v_lo = ca.fmax(v_lo - du_lin, -u_lin)
            p_hi, p_lo = p_hi + dt * v_hi, p_lo + dt * v_lo
            lo_rows.append(ca.fmin(ca.DM(self.ws_lo), p_hi - _RELAX_MARGIN_M))
            hi_rows.append(ca.fmax(ca.DM(self.ws_hi), p_lo + _RELAX_MARGIN_M))
            # Smallest reachable nᵀ(p − clip): each axis moving against n as fast as allowed.
            os_best = os_best + dt * ca.dot(nvec, ca.if_else(nvec > 0, v_lo, v_hi))
            os_hi.append(ca.fmax(r, os_best + _RELAX_MARGIN_M))
            # Largest reachable mᵀ(p − centre): each axis moving along m as fast as allowed.
            ko_best = ko_best + dt * ca.dot(mvec, ca.if_else(mvec > 0, v_hi, v_lo))
            ko_lo.append(ca.fmin(r_keep, ko_best - _RELAX_MARGIN_M))
        u_max = ca.DM(np.tile(self.u_max, H))
        du_max = ca.DM(np.tile(self.du_max, H))
        lbg = ca.vertcat(-u_max, -du_max, *lo_rows, -ca.inf * ca.DM.ones(H), *yaw_lo, *ko_lo)
        ubg = ca.vertcat(u_max, du_max, *hi_rows, *os_hi, *yaw_hi, ca.inf * ca.DM.ones(H))
        n_relaxed = ca.sum1(ca.vertcat(*[
            ca.sum1(lo_rows[k] < ca.DM(self.ws_lo)) + ca.sum1(hi_rows[k] > ca.DM(self.ws_hi)) + (os_hi[k] > r)
            + (yaw_lo[k] < -yaw_lim) + (yaw_hi[k] > yaw_lim) + (ko_lo[k] < r_keep) for k in range(H)
        ]))  # fmt: skip
        # Move the constant parts of g to the bounds: l ≤ A z + g(0) ≤ u  ⇔  l − g(0) ≤ A z ≤ u − g(0).
        A = ca.jacobian(g, z)
        g0 = ca.substitute(g, z, ca.DM.zeros(self.n_z))
        P = ca.triu(ca.hessian(cost, z)[0])
        q = ca.substitute(ca.gradient(cost, z), z, ca.DM.zeros(self.n_z))
        c0 = ca.vertcat(ca.substitute(cost, z, ca.DM.zeros(self.n_z)), n_relaxed)
        self._P_sp, self._A_sp = P.sparsity(), A.sparsity()
        self._nnz_P, self._nnz_A = P.nnz(), A.nnz()
        self.n_con = g.size1()
        out = ca.vertcat(ca.vertcat(*P.nonzeros()), q, ca.vertcat(*A.nonzeros()), lbg - g0, ubg - g0, c0)
        pvec = ca.vertcat(*[ca.vec(v) for v in sym.values()])
        self._qp_numbers = ca.Function("mpc_qp", [pvec], [out], ["params"], ["numbers"])
        self._slices = np.cumsum([0, self._nnz_P, self.n_z, self._nnz_A, self.n_con, self.n_con, 2])
        # Zero-copy evaluation into fixed numpy buffers (a plain Function call costs ~8x more in conversions).
        self._params = np.zeros(pvec.size1())
        self._offsets = np.cumsum([0, *self._param_sizes])
        self._numbers = np.zeros(out.size1())
        self._buffer, self._evaluate = self._qp_numbers.buffer()
        self._buffer.set_arg(0, memoryview(self._params))
        self._buffer.set_res(0, memoryview(self._numbers))

    def _csc(self, sparsity: ca.Sparsity, data: np.ndarray) -> sp.csc_matrix:
        """A scipy CSC matrix with CasADi's (structural) pattern: explicit zeros are kept, so updates keep their order."""
        return sp.csc_matrix((data, np.array(sparsity.row()), np.array(sparsity.colind())), shape=(sparsity.size1(), sparsity.size2()))

    def _setup_solver(self) -> None:
        # Set up with a random, fully populated instance so no structural nonzero is numerically zero at setup.
        rng = np.random.default_rng(0)
        x = np.concatenate([rng.uniform(0.1, 1.0, n) for n in self._param_sizes])
        self._params[:] = x
        self._evaluate()
        P, q, A, l, u, _ = (v.copy() for v in self._unpack(self._numbers))
        o = self.config.osqp
        self._solver = osqp.OSQP()
        self._solver.setup(
            self._csc(self._P_sp, P), q, self._csc(self._A_sp, A), l, u,
            verbose=False, polishing=False, warm_starting=True, eps_abs=o.eps_abs, eps_rel=o.eps_rel,
            max_iter=o.max_iter, time_limit=o.time_limit_s if o.time_limit_s > 0 else 1e10,  # OSQP 1.x rejects 0: 1e10 s = no cap
            rho=o.rho, adaptive_rho=o.adaptive_rho,
            adaptive_rho_interval=o.adaptive_rho_interval,
            check_termination=o.check_termination,
        )  # fmt: skip
        self.reset()

    def _unpack(self, numbers: np.ndarray) -> tuple[np.ndarray, ...]:
        s = self._slices
        return tuple(numbers[s[i] : s[i + 1]] for i in range(6))

    def reset(self) -> None:
        """Forget the warm start (a new task or after a fault)."""
        self._solver.warm_start(x=np.zeros(self.n_z), y=np.zeros(self.n_con))

    # --- per tick ----------------------------------------------------------------------------------------------
    def safe_twist(self, u_prev: np.ndarray) -> np.ndarray:
        """u_prev (clipped to the twist bounds) decelerated towards zero by at most the acceleration bound over dt."""
        u = np.asarray(u_prev, dtype=float).reshape(-1)
        if u.shape != (self.n_u,) or not np.all(np.isfinite(u)):
            return np.zeros(self.n_u)
        u = np.clip(u, -self.u_max, self.u_max)
        return np.sign(u) * np.maximum(np.abs(u) - self.du_max, 0.0)

    def _fallback(self, t0: float, status: MPCStatus, u_prev: np.ndarray, message: str, iterations: int = 0) -> MPCSolution:
        u = self.safe_twist(u_prev)
        nan_states = np.full((self.H + 1, self.N, self.d), np.nan)
        return MPCSolution(
            twist=u, status=status, cost=float("nan"), iterations=iterations, solve_time_s=time.perf_counter() - t0,
            predicted_states=nan_states, controls=np.tile(u, (self.H, 1)), message=message,
        )  # fmt: skip

    def solve(
        self,
        keypoints: np.ndarray,
        target: np.ndarray,
        f0: np.ndarray,
        J: np.ndarray,
        u_ref: np.ndarray,
        u_prev: np.ndarray,
        keypoint_weights: np.ndarray | None = None,
        gripper_m: np.ndarray | None = None,
        clip_m: np.ndarray | None = None,
        gripper_yaw_rad: float | None = None,
        keepout_center_m: np.ndarray | None = None,
        keepout_radius_m: float | None = None,
    ) -> MPCSolution:
        """Plan from the current keypoints; never raises.

        keypoints, target: (N, d) m (or (N·d,)), table frame, clip end first, gripper last; f0: (N, d) or (N·d,) m/s;
        J: (N·d, n_u); u_ref: (n_u,) the control the model was linearised at; u_prev: (n_u,) the twist applied last tick;
        keypoint_weights: (N,) ≥ 0 (default: config.keypoint_weight each); gripper_m: (d,) gripper position (default:
        the last keypoint); clip_m: (d,) clip position (default: the first keypoint); gripper_yaw_rad: the gripper's yaw
        about table z (rad) — given, the yaw-deviation bound is enforced, else it is inactive; keepout_center_m (d,) and
        keepout_radius_m: a disk the gripper must stay out of (the robot base's singular region), else inactive.
        """
        t0 = time.perf_counter()
        N, d, n_u, n_x = self.N, self.d, self.n_u, self.n_x
        try:
            X0 = np.asarray(keypoints, dtype=float).reshape(n_x)
            Xs = np.asarray(target, dtype=float).reshape(n_x)
            f = np.asarray(f0, dtype=float).reshape(n_x)
            Jm = np.asarray(J, dtype=float)
            if Jm.shape != (n_x, n_u):
                raise ValueError(f"J has shape {Jm.shape}, expected {(n_x, n_u)}")
            ur = np.asarray(u_ref, dtype=float).reshape(n_u)
            up = np.asarray(u_prev, dtype=float).reshape(n_u)
            w = np.full(N, self.config.keypoint_weight) if keypoint_weights is None else np.asarray(keypoint_weights, dtype=float).reshape(N)
            p0 = X0.reshape(N, d)[-1] if gripper_m is None else np.asarray(gripper_m, dtype=float).reshape(d)
            c = X0.reshape(N, d)[0] if clip_m is None else np.asarray(clip_m, dtype=float).reshape(d)
        except (TypeError, ValueError) as err:
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, f"bad input shape: {err}")
        if (w < 0).any():
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, "negative keypoint weight")
        up = np.minimum(np.maximum(up, -self.u_max), self.u_max)  # keeps the rate constraint of u(0) feasible (NaN stays NaN)
        radial = p0 - c
        dist = math.sqrt(float(radial @ radial)) if np.isfinite(radial).all() else float("nan")
        n = radial / dist if dist > 1e-9 else np.eye(d)[0]
        r_xy = radial[:2]
        r2 = float(r_xy @ r_xy)
        if gripper_yaw_rad is None or not r2 > 1e-12 or n_u == d:  # (n_u == d: no rotation input to bound)
            dev0, gchord, yaw_lim = 0.0, (0.0, 0.0), _YAW_INACTIVE
        else:
            chord = math.atan2(float(r_xy[1]), float(r_xy[0]))
            dev0 = (float(gripper_yaw_rad) - chord + math.pi) % (2.0 * math.pi) - math.pi
            gchord, yaw_lim = (-float(r_xy[1]) / r2, float(r_xy[0]) / r2), self.config.yaw_deviation_max_rad
        buf, o = self._params, self._offsets
        if keepout_center_m is None or keepout_radius_m is None:
            kc, km, kr = np.zeros(d), np.eye(d)[0], _KEEPOUT_INACTIVE
        else:
            kc = np.asarray(keepout_center_m, dtype=float).reshape(-1)[:d]
            off = p0 - kc
            dk = math.sqrt(float(off @ off)) if np.isfinite(off).all() else float("nan")
            km = off / dk if dk > 1e-9 else np.eye(d)[0]
            kr = float(keepout_radius_m)
        numbers = QPParams(keypoints=X0, target=Xs, f0=f, jacobian=Jm, u_ref=ur, u_prev=up, weights=w, gripper=p0, clip=c,
                           stretch_dir=n, yaw_dev0=dev0, chord_grad=gchord, yaw_limit=yaw_lim, keepout_centre=kc,
                           keepout_dir=km, keepout_radius=kr)
        for i, v in enumerate(numbers.values()):
            buf[o[i] : o[i + 1]] = np.ravel(v, order="F")  # column-major, as CasADi's vec() stacks a matrix
        if not np.isfinite(buf).all():  # every input is in the parameter vector: one check covers them all
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, "non-finite input")
        self._evaluate()
        P, q, A, l, u, c0 = self._unpack(self._numbers)
        try:
            self._solver.update(Px=P, Ax=A, q=q, l=l, u=u)
            res = self._solver.solve(raise_error=False)
        except Exception as err:  # noqa: BLE001 - OSQP raises on numerical failure; the loop must go on
            self.reset()
            return self._fallback(t0, MPCStatus.FAILED, up, f"osqp error: {err}")
        info = res.info
        st = info.status_val
        S = osqp.SolverStatus
        if st == S.OSQP_SOLVED:
            status = MPCStatus.SOLVED
        elif st == S.OSQP_SOLVED_INACCURATE:
            status = MPCStatus.SOLVED_INACCURATE
        elif st == S.OSQP_TIME_LIMIT_REACHED:
            self.reset()
            return self._fallback(t0, MPCStatus.TIMEOUT, up, "osqp time limit", info.iter)
        else:
            self.reset()
            return self._fallback(t0, MPCStatus.FAILED, up, f"osqp: {info.status}", info.iter)
        x = np.asarray(res.x, dtype=float)
        if not np.all(np.isfinite(x)):
            self.reset()
            return self._fallback(t0, MPCStatus.FAILED, up, "osqp returned non-finite solution", info.iter)
        Useq = x[: self.H * n_u].reshape(self.H, n_u)
        twist = np.clip(Useq[0], np.maximum(-self.u_max, up - self.du_max), np.minimum(self.u_max, up + self.du_max))
        Xk = X0 + self.dt * np.cumsum(f + (Useq - ur) @ Jm.T, axis=0)
        states = np.vstack([X0, Xk]).reshape(self.H + 1, N, d)
        return MPCSolution(
            twist=twist, status=status, cost=float(info.obj_val + c0[0]) / self.config.cost_scale, iterations=int(info.iter),
            solve_time_s=time.perf_counter() - t0, predicted_states=states, controls=Useq,
            constraints_relaxed=bool(c0[1] > 0),
        )  # fmt: skip
