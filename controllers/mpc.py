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
- CasADi differentiates the symbolic cost and constraints once (`controllers.condensed_qp`, shared with the two-arm MPC) (`hessian`, `jacobian`) and emits one `Function` mapping the
  tick's numbers (X0, X*, f0, J, u_ref, u_prev, weights, gripper, clip, n) to the nonzeros of P (upper triangle) and A
  and the vectors q, l, u. The sparsity pattern is fixed, so OSQP is set up once and only `update(Px, Ax, q, l, u)` runs
  per tick; OSQP warm-starts from the previous primal/dual solution.
- The applied twist is clipped to the twist and rate bounds (ADMM satisfies them only to eps). A failed, timed-out or
  invalid problem yields a safe command: u_prev decelerated towards zero within the acceleration bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from coiler.core.errors import ConfigError
from controllers.condensed_qp import (
    RELAX_MARGIN_M,
    RELAX_MARGIN_RAD,
    CondensedMPC,
    InvalidInput,
    MPCSolution,
    MPCStatus,
    PackedParams,
    highest_rate,
    lowest_rate,
    reachable,
)
from controllers.config import MPCConfig

__all__ = ["LinearizedMPC", "MPCSolution", "MPCStatus", "QPParams"]

_YAW_INACTIVE = 1e6  # yaw-deviation bound used when the caller gives no gripper yaw
_KEEPOUT_INACTIVE = -1e6  # keep-out radius used when the caller gives no keep-out disk


@dataclass(frozen=True)
class QPParams(PackedParams):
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

    @staticmethod
    def shapes(N: int, d: int, n_u: int) -> dict[str, tuple[int, ...]]:
        """Each field's shape (a matrix is packed column-major)."""
        n_x = N * d
        return {"keypoints": (n_x,), "target": (n_x,), "f0": (n_x,), "jacobian": (n_x, n_u), "u_ref": (n_u,),
                "u_prev": (n_u,), "weights": (N,), "gripper": (d,), "clip": (d,), "stretch_dir": (d,), "yaw_dev0": (),
                "chord_grad": (2,), "yaw_limit": (), "keepout_centre": (d,), "keepout_dir": (d,), "keepout_radius": ()}


class LinearizedMPC(CondensedMPC):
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
        self._init_bounds()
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
        u_prev = sym.u_prev
        p0, clip, nvec = sym.gripper, sym.clip, sym.stretch_dir
        dev0, gchord, yaw_lim = sym.yaw_dev0, sym.chord_grad, sym.yaw_limit
        kcen, mvec, r_keep = sym.keepout_centre, sym.keepout_dir, sym.keepout_radius

        U = ca.SX.sym("U", n_u, H)
        cost = self._horizon_cost(U, sym.keypoints, sym.target, sym.f0, sym.jacobian, sym.u_ref, u_prev, sym.weights)
        p = p0
        ws_rows, os_rows, yaw_rows, ko_rows = [], [], [], []
        for k in range(H):
            p = p + dt * U[:d, k]
            ws_rows.append(p)
            os_rows.append(ca.dot(nvec, p - clip))
            ko_rows.append(ca.dot(mvec, p - kcen))
            yaw_rows.append(dev0 + dt * ca.sum1(U[n_u - 1, : k + 1].T) - ca.dot(gchord, p[:2] - p0[:2]))

        # Constraint rows g(z) with bounds; all affine in z.
        in_rows, in_lo, in_hi, _ = self._input_rows(U, u_prev)
        ws = ca.vertcat(*ws_rows)  # (H*d,) gripper positions
        os_ = ca.vertcat(*os_rows)  # (H,) gripper distance from the clip along n
        g = ca.vertcat(in_rows, ws, os_, *yaw_rows, *ko_rows)
        # Reachable extremes of the gripper position per axis (accelerating at the bound from u_prev, clipped to the twist
        # bound): the state bounds are relaxed to these when the configured ones are out of reach.
        r = cfg.overstretch_fraction * self.fiber_length_m
        lo_rows, hi_rows, os_hi = [], [], []
        os_best = ca.dot(nvec, p0 - clip)
        ko_best = ca.dot(mvec, p0 - kcen)
        ko_lo = []
        w_hi = w_lo = u_prev[n_u - 1]
        dev_lo = dev_hi = dev0
        yaw_lo, yaw_hi = [], []
        for v_lo, v_hi, p_lo, p_hi in reachable(p0, u_prev[:d], self.u_max[:d], self.du_max[:d], H, dt):
            # Reachable yaw-deviation extremes: yaw rate at its bound, the gripper moving to change the chord most.
            w_hi = ca.fmin(w_hi + self.du_max[n_u - 1], self.u_max[n_u - 1])
            w_lo = ca.fmax(w_lo - self.du_max[n_u - 1], -self.u_max[n_u - 1])
            v_hi2, v_lo2 = v_hi[:2], v_lo[:2]
            dev_hi = dev_hi + dt * (w_hi - ca.sum1(ca.fmin(gchord * v_hi2, gchord * v_lo2)))
            dev_lo = dev_lo + dt * (w_lo - ca.sum1(ca.fmax(gchord * v_hi2, gchord * v_lo2)))
            yaw_lo.append(ca.fmin(-yaw_lim, dev_hi - RELAX_MARGIN_RAD))
            yaw_hi.append(ca.fmax(yaw_lim, dev_lo + RELAX_MARGIN_RAD))
            lo_rows.append(ca.fmin(ca.DM(self.ws_lo), p_hi - RELAX_MARGIN_M))
            hi_rows.append(ca.fmax(ca.DM(self.ws_hi), p_lo + RELAX_MARGIN_M))
            # Smallest reachable nᵀ(p − clip), largest reachable mᵀ(p − centre).
            os_best = os_best + dt * lowest_rate(nvec, v_lo, v_hi)
            os_hi.append(ca.fmax(r, os_best + RELAX_MARGIN_M))
            ko_best = ko_best + dt * highest_rate(mvec, v_lo, v_hi)
            ko_lo.append(ca.fmin(r_keep, ko_best - RELAX_MARGIN_M))
        lbg = ca.vertcat(in_lo, *lo_rows, -ca.inf * ca.DM.ones(H), *yaw_lo, *ko_lo)
        ubg = ca.vertcat(in_hi, *hi_rows, *os_hi, *yaw_hi, ca.inf * ca.DM.ones(H))
        n_relaxed = ca.sum1(ca.vertcat(*[
            ca.sum1(lo_rows[k] < ca.DM(self.ws_lo)) + ca.sum1(hi_rows[k] > ca.DM(self.ws_hi)) + (os_hi[k] > r)
            + (yaw_lo[k] < -yaw_lim) + (yaw_hi[k] > yaw_lim) + (ko_lo[k] < r_keep) for k in range(H)
        ]))  # fmt: skip
        self._compile(sym, [int(np.prod(shapes[name])) for name in QPParams.names()], U, cost, g, lbg, ubg, n_relaxed)

    # --- per tick ----------------------------------------------------------------------------------------------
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
        N, d, n_u = self.N, self.d, self.n_u

        def ends(X0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            p0 = X0.reshape(N, d)[-1] if gripper_m is None else np.asarray(gripper_m, dtype=float).reshape(d)
            return p0, X0.reshape(N, d)[0] if clip_m is None else np.asarray(clip_m, dtype=float).reshape(d)

        try:
            (X0, Xs, f, Jm, ur, up, w), (p0, c) = self._model_inputs(keypoints, target, f0, J, u_ref, u_prev, keypoint_weights, ends)
        except InvalidInput as err:
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, str(err))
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
        if not self._pack(numbers):
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, "non-finite input")
        return self._run(t0, up, X0, f, ur, Jm)
