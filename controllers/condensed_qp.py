"""The keypoint MPC's QP plumbing: the condensed tracking cost, reachable-set relaxation, CasADi → OSQP.

`controllers.mpc.LinearizedMPC` (every cell, its constraint rows from the control layout) subclasses `CondensedMPC`, which
- builds the cost Σ_k (X(k) − X*)ᵀW_k(X(k) − X*) + u(k)ᵀRu(k) + Δu(k)ᵀSΔu(k) (+ u(H−1)ᵀR_end u(H−1)) of the linearised keypoint model
  X(k+1) = X(k) + dt·(f0 + J·(u(k) − u_ref)) in condensed form (decision vector: the control sequence);
- compiles cost and affine constraints once into one CasADi `Function` emitting the nonzeros of P, A and q, l, u, and
  sets OSQP up once on that fixed sparsity (warm start; per tick only `update` and `solve`);
- turns OSQP's outcome into an `MPCSolution`, or the safe decelerating twist (u_prev decelerated within the rate bound).

`reachable` and the `relax_*` helpers give the feasibility-preserving bounds: a state bound the current state cannot
meet is relaxed to the best value the twist and rate bounds reach by then, so the QP stays feasible.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from coiler.core.errors import ConfigError

RELAX_MARGIN_M = 1e-4  # a relaxed bound sits this far beyond the reachable extreme, so the feasible set keeps an interior
RELAX_MARGIN_RAD = 1e-3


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
    controls: (H, n_u) the planned controls (the safe command repeated if not solved); constraints_relaxed: a state
    bound had to be relaxed because the current state made it unreachable; message: reason for a non-solved status.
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


class InvalidInput(ValueError):
    """A solve input the MPC rejects; its message is the safe fallback's."""


class PackedParams:
    """Mixin of the per-tick parameter dataclasses: the same struct holds the symbols (at build) and the numbers (per
    tick); fields are packed in declaration order, a matrix column-major (as CasADi's vec())."""

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The fields in the packing order."""
        return tuple(f.name for f in fields(cls))

    def values(self) -> tuple:
        """The fields' values in the packing order."""
        return tuple(getattr(self, name) for name in self.names())


def broadcast(values: list[float], n: int, name: str) -> np.ndarray:
    """A per-input config list as (n,): one value for every input, or exactly n."""
    if len(values) == 1:
        return np.full(n, float(values[0]))
    if len(values) != n:
        raise ConfigError(f"mpc config: field '{name}': expected 1 or {n} values (one per control input), got {len(values)}")
    return np.asarray(values, dtype=float)


def reachable(p0: Any, v0: Any, v_max: np.ndarray, dv_max: np.ndarray, H: int, dt: float) -> Iterator[tuple[Any, Any, Any, Any]]:
    """Per step k = 1..H the reachable extremes (v_lo, v_hi, p_lo, p_hi) of an integrated signal p(k) = p0 + dt·Σ_{j<k} v(j)
    whose rate v starts at v0 and moves by at most dv_max per step within ±v_max (per axis; symbolic)."""
    v_hi = v_lo = v0
    p_hi = p_lo = p0
    vm, dvm = ca.DM(v_max), ca.DM(dv_max)
    for _ in range(H):
        v_hi = ca.fmin(v_hi + dvm, vm)
        v_lo = ca.fmax(v_lo - dvm, -vm)
        p_hi, p_lo = p_hi + dt * v_hi, p_lo + dt * v_lo
        yield v_lo, v_hi, p_lo, p_hi


def lowest_rate(normal: Any, v_lo: Any, v_hi: Any) -> Any:
    """Smallest reachable normalᵀv: each axis moving against the normal as fast as allowed."""
    return ca.dot(normal, ca.if_else(normal > 0, v_lo, v_hi))


def highest_rate(normal: Any, v_lo: Any, v_hi: Any) -> Any:
    """Largest reachable normalᵀv: each axis moving along the normal as fast as allowed."""
    return ca.dot(normal, ca.if_else(normal > 0, v_hi, v_lo))


class CondensedMPC:
    """Base of the condensed keypoint MPCs: bounds from the config, the cost, the compiled QP and the OSQP solve.

    A subclass sets N, d, n_u, H, dt, n_x, config, calls `_init_bounds`, builds its symbols, cost (`_horizon_cost`) and
    constraint rows, then `_compile(...)` and `_setup_solver()`; per tick it packs its numbers (`_pack`) and calls
    `_run`. Config fields used: horizon, dt_s, terminal_weight, cost_scale, effort/rate weights, twist/accel bounds, osqp.
    """

    N: int
    d: int
    n_u: int
    H: int
    dt: float
    n_x: int
    config: Any

    def _per_input(self, values: list[float], name: str) -> np.ndarray:
        """A per-input config list as (n_u,) (`broadcast`; a subclass may accept other layouts)."""
        return broadcast(values, self.n_u, name)

    def _init_bounds(self) -> None:
        cfg = self.config
        self.u_max = self._per_input(cfg.twist_max, "twist_max")
        self.du_max = self._per_input(cfg.accel_max, "accel_max") * self.dt
        self.R = self._per_input(cfg.effort_weight, "effort_weight")
        self.S = self._per_input(cfg.rate_weight, "rate_weight")
        self.R_end = self._per_input(cfg.end_twist_weight, "end_twist_weight")

    # --- build (once) ----------------------------------------------------------------------------------------
    def _horizon_cost(self, U: Any, X0: Any, Xs: Any, f0: Any, J: Any, u_ref: Any, u_prev: Any, w: Any,
                      sums: Any = None) -> Any:
        """The scaled cost of the control sequence U (n_u, H), symbolic.

        Tracking, exactly rewritten so CasADi differentiates small shared sub-expressions instead of the state rollout:
        with a = X0 − X*, b = dt·(f0 − J u_ref), s_k = Σ_{j≤k} u(j), the error at step k+1 is e = a + (k+1)·b + dt·J·s_k,
        so eᵀWe = aᵀWa + 2·dt·(gₐ + (k+1)·g_b)ᵀ s_k + dt²·s_kᵀ M s_k with M = JᵀWJ, gₐ = JᵀWa, g_b = JᵀWb (each computed
        once per evaluation: SX nodes are shared). W = diag(per-keypoint weights ⊗ 1_d), ×terminal_weight at k = H.
        ``sums`` (n_u, H): the s_k as their own symbols (the sums formulation: U is then their differences), so the
        tracking Hessian is block diagonal in them; None: s_k = Σ_{j≤k} u(j) (condensed).
        """
        N, d, n_u, H, dt = self.N, self.d, self.n_u, self.H, self.dt
        cfg = self.config
        Wdiag = ca.repmat(ca.reshape(w, 1, N), d, 1)  # (d, N): weight of coordinate j of keypoint i
        Wvec = ca.vec(Wdiag)  # (N*d,) keypoint-major, matches X = [x1, y1, (z1,) x2, ...]
        a = X0 - Xs
        b = dt * (f0 - ca.mtimes(J, u_ref))
        WJ = ca.mtimes(ca.diag(Wvec), J)
        M = ca.mtimes(J.T, WJ)
        ga, gb = ca.mtimes(WJ.T, a), ca.mtimes(WJ.T, b)
        aWa, aWb, bWb = ca.dot(Wvec * a, a), ca.dot(Wvec * a, b), ca.dot(Wvec * b, b)
        cost = 0
        s = ca.SX.zeros(n_u)
        u_last = u_prev
        for k in range(H):
            uk = U[:, k]
            s = s + uk if sums is None else sums[:, k]
            m = k + 1
            weight = cfg.terminal_weight if k == H - 1 else 1.0
            cost += weight * (aWa + 2 * m * aWb + m * m * bWb + 2 * dt * ca.dot(ga + m * gb, s) + dt * dt * ca.dot(s, ca.mtimes(M, s)))
            cost += ca.dot(ca.DM(self.R) * uk, uk)
            du = uk - u_last
            cost += ca.dot(ca.DM(self.S) * du, du)
            u_last = uk
        if np.any(self.R_end > 0):  # the plan ends at rest (no term at all for zero weights: the QP stays as it was)
            cost += ca.dot(ca.DM(self.R_end) * u_last, u_last)
        return cfg.cost_scale * cost  # conditioning only: OSQP's absolute tolerances then match the cost's scale

    def _input_rows(self, U: Any, u_prev: Any) -> tuple[Any, Any, Any, Any]:
        """The twist and rate rows (g, lower, upper, count): |u(k)| ≤ twist_max, |u(k) − u(k−1)| ≤ accel_max·dt."""
        H = self.H
        P_rows = ca.vec(U)
        D_rows = ca.vec(ca.horzcat(U[:, 0] - u_prev, U[:, 1:] - U[:, :-1]))
        u_max = ca.DM(np.tile(self.u_max, H))
        du_max = ca.DM(np.tile(self.du_max, H))
        return ca.vertcat(P_rows, D_rows), ca.vertcat(-u_max, -du_max), ca.vertcat(u_max, du_max), 2 * H * self.n_u

    def _compile(self, params: PackedParams, param_sizes: list[int], U: Any, cost: Any, g: Any, lbg: Any, ubg: Any,
                 n_relaxed: Any, z: Any = None) -> None:
        """One CasADi Function from the packed parameters to the QP's numbers; zero-copy buffers for it. z: the decision
        symbols (default vec(U): the condensed form; `_controls` maps a solution back to U)."""
        z = ca.vec(U) if z is None else z
        self.n_z = z.size1()
        self._param_sizes = param_sizes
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
        pvec = ca.vertcat(*[ca.vec(v) for v in params.values()])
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
            check_termination=o.check_termination, scaling=o.scaling,
        )  # fmt: skip
        self.reset()

    def _unpack(self, numbers: np.ndarray) -> tuple[np.ndarray, ...]:
        s = self._slices
        return tuple(numbers[s[i] : s[i + 1]] for i in range(6))

    def reset(self) -> None:
        """Forget the warm start (a new task or after a fault)."""
        self._solver.warm_start(x=np.zeros(self.n_z), y=np.zeros(self.n_con))

    # --- per tick ----------------------------------------------------------------------------------------------
    def _controls(self, x: np.ndarray) -> np.ndarray:
        """(H, n_u) the control sequence of a QP solution x (condensed: x is vec(U))."""
        return x[: self.H * self.n_u].reshape(self.H, self.n_u)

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

    def _model_inputs(self, keypoints: Any, target: Any, f0: Any, J: Any, u_ref: Any, u_prev: Any, keypoint_weights: Any,
                      extra: Callable[[np.ndarray], tuple]) -> tuple[tuple[np.ndarray, ...], tuple]:
        """(X0, X*, f0, J, u_ref, u_prev, w) as float arrays of the QP's sizes, u_prev clipped to the twist bounds (keeps the
        rate constraint of u(0) feasible; NaN stays NaN), and ``extra(X0)``: the subclass's own inputs parsed. A wrong
        shape (TypeError / ValueError in the parsing) or a negative weight raises `InvalidInput`."""
        N, n_u, n_x = self.N, self.n_u, self.n_x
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
            more = extra(X0)
        except (TypeError, ValueError) as err:
            raise InvalidInput(f"bad input shape: {err}") from None
        if (w < 0).any():
            raise InvalidInput("negative keypoint weight")
        return (X0, Xs, f, Jm, ur, np.minimum(np.maximum(up, -self.u_max), self.u_max), w), more

    def _pack(self, numbers: PackedParams) -> bool:
        """Write the tick's numbers into the parameter buffer; False if any is not finite."""
        buf, o = self._params, self._offsets
        for i, v in enumerate(numbers.values()):
            buf[o[i] : o[i + 1]] = np.ravel(v, order="F")  # column-major, as CasADi's vec() stacks a matrix
        return bool(np.isfinite(buf).all())  # every input is in the parameter vector: one check covers them all

    def _run(self, t0: float, up: np.ndarray, X0: np.ndarray, f: np.ndarray, ur: np.ndarray, Jm: np.ndarray) -> MPCSolution:
        """Evaluate the packed QP, solve it (warm start) and return the plan, or the safe command; never raises."""
        N, d = self.N, self.d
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
        Useq = self._controls(x)
        twist = np.clip(Useq[0], np.maximum(-self.u_max, up - self.du_max), np.minimum(self.u_max, up + self.du_max))
        Xk = X0 + self.dt * np.cumsum(f + (Useq - ur) @ Jm.T, axis=0)
        states = np.vstack([X0, Xk]).reshape(self.H + 1, N, d)
        return MPCSolution(
            twist=twist, status=status, cost=float(info.obj_val + c0[0]) / self.config.cost_scale, iterations=int(info.iter),
            solve_time_s=time.perf_counter() - t0, predicted_states=states, controls=Useq,
            constraints_relaxed=bool(c0[1] > 0),
        )  # fmt: skip
