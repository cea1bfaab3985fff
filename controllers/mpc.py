"""Linearised keypoint MPC of every cell: CasADi builds the QP once, OSQP solves it every tick with updated numbers.

Model (the predictor linearised at the current history and the control u_ref, paper §4):
    X(k+1) = X(k) + dt·(f0 + J·(u(k) − u_ref)),   k = 0 … H−1,   X(0) = the measured keypoints,
X: the N keypoints stacked (N·d,) m, table frame; u: the arms' twists as the control layout says
(`controllers.layout.ControlLayout`: planar one arm (vx, vy m/s, ωz rad/s), two arms (v, ω) each). Cost:
    Σ_{k=1..H} (X(k) − X*)ᵀ W_k (X(k) − X*) + Σ_k u(k)ᵀ R u(k) + Σ_k Δu(k)ᵀ S Δu(k) + u(H−1)ᵀ R_end u(H−1),
W = diag(per-keypoint weights ⊗ 1_d), W_H = terminal_weight · W, Δu(0) = u(0) − u_prev (R effort_weight, S rate_weight,
R_end end_twist_weight: the two-arm cell weighs rotation by its rate and the plan's end, not its effort). Per arm a its gripper position
and tool rotation (a rotation vector relative to now) over the horizon are
    p_a(k) = p_a0 + dt Σ_{j<k} v_a(j),   θ_a(k) = dt Σ_{j<k} ω_a(j),   k = 1..H.
Constraints, each built where the layout gives it something to act on:
- |u(k)| ≤ twist_max;  |Δu(k)| ≤ accel_max·dt;
- workspace: p_a(k) in arm a's box; in 3D the z lower bound is also the gripper height above the table;
- fiber ends: with n the current unit chord from the fiber's first end (the clip, or arm 0) to its last (the arm, or
  arm 1), nᵀ(p_last(k) − p_first(k)) ≤ overstretch_fraction·L (a tangent half-plane of the ball, re-linearised every
  tick: exact along n, first-order accurate sideways over one horizon), and ≥ min_distance_m with two arms (conservative:
  |p_1 − p_0| ≥ nᵀ(p_1 − p_0));
- yaw deviation (an arm turning about the vertical alone, when its yaw is given): |yaw(k) − chord(p(k))| ≤
  yaw_deviation_max_rad, chord = direction from the fiber's other end to the gripper, yaw(k) = yaw0 + θ_z(k), the chord
  linearised about p0 (the other end held where it is now);
- orientation cone (an arm whose tool tilts, when the tool axes are given): the tool axis z_a within cone_half_angle_rad
  of its start direction s_a: s_aᵀz_a0 + (z_a0 × s_a)ᵀθ_a(k) ≥ cos α (z_a(k) ≈ z_a0 + θ_a(k) × z_a0, linearised about the
  current axis, re-linearised every tick; the neglected term is second order in the rotation over one tick);
- keep-out (when the arms' bases are given): for every arm a and base b, m_abᵀ(p_a(k) − c_b) ≥ base_keepout_radius_m,
  m_ab the horizontal unit direction c_b → p_a0 — the gripper stays outside a vertical cylinder about the base axis,
  whose centre is a shoulder/wrist singularity where damped least squares lets the TCP height drift (measured: the
  planar TCP 6.5 mm into the table at 0.2 m from the base axis); a half-plane re-linearised every tick;
- between two arms (arm_separation_m set): with e the horizontal unit direction base 0 → base 1 and c their midpoint,
  eᵀ(p_0(k) − c) ≤ −s and eᵀ(p_1(k) − c) ≥ s: each TCP stays on its own arm's side.

Choices (written down because the paper gives no MPC detail):
- **Condensed** formulation: the keypoint states are eliminated (they are affine in the controls); the decision vector
  is the control sequence U (H·n_u; planar: a 30-variable QP instead of carrying 26·H more variables), or with
  ``formulation: sums`` the running sums s_k = Σ_{j≤k} u(j) (u(k) = s_k − s_{k−1}): the error at step k+1 depends on
  s_k alone, so the tracking Hessian is block diagonal and every position / rotation row touches one step (two arms:
  984 + 912 nonzeros in P and A instead of the dense 7260 + 2328; the same optimum).
- **Hard state constraints with feasibility-preserving bounds** instead of slack variables: if the current state
  violates a bound (or cannot brake in time), the bound at step k is relaxed to the best value the twist and rate
  bounds can reach by then (per axis, braking/accelerating at the bound from u_prev), so the QP is always feasible and
  the plan steers back as fast as allowed; `MPCSolution.constraints_relaxed` reports it. (Soft constraints with an exact
  L1 penalty were tried first: a penalty large enough to be exact made OSQP 4–10× slower.)
- CasADi differentiates the symbolic cost and constraints once (`controllers.condensed_qp`) and emits one `Function`
  mapping the tick's numbers (`QPParams`) to the nonzeros of P (upper triangle) and A and the vectors q, l, u. The
  sparsity pattern is fixed, so OSQP is set up once and only `update(Px, Ax, q, l, u)` runs per tick; OSQP warm-starts
  from the previous primal/dual solution. Rows are grouped by constraint (all steps of one, then the next).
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
from controllers.layout import ControlLayout

__all__ = ["LinearizedMPC", "MPCSolution", "MPCStatus", "QPParams"]

_YAW_INACTIVE = 1e6  # yaw-deviation bound used when the caller gives no gripper yaw
_KEEPOUT_INACTIVE = -1e6  # keep-out radius used when the caller gives no bases
_DOWN = np.array([0.0, 0.0, -1.0])  # a tool axis that is not given or zero: pointing down


@dataclass(frozen=True)
class QPParams(PackedParams):
    """The numbers that change from tick to tick, by name: the input of the CasADi function that emits the QP.

    The same struct holds the symbols (at build) and the numbers (per tick); `values()` gives them in the packing order.
    N keypoints of dimension d, n_u controls, n_x = N·d, k arms; positions in the table frame (m); a matrix's columns
    are per arm (or per yaw / cone arm, arm-base pair, arm pair).
    """

    keypoints: Any  # X0 (n_x,): the measured keypoints, keypoint-major
    target: Any  # X* (n_x,)
    f0: Any  # (n_x,) m/s: the model's drift at the linearisation point
    jacobian: Any  # J (n_x, n_u): keypoint velocity per unit control
    u_ref: Any  # (n_u,) the control the model was linearised at
    u_prev: Any  # (n_u,) the twist applied last tick
    weights: Any  # (N,) per-keypoint cost weights
    grippers: Any  # (d, k) p_a0, the grippers' positions now
    clip: Any  # (d,) the clipped end (unused when every end is held)
    chord_dir: Any  # n (d,) unit direction from the fiber's first end to its last: the distance half-planes' normal
    yaw_dev0: Any  # (k_yaw,) gripper yaw − chord direction, now (rad)
    chord_grad: Any  # (2, k_yaw) gradient of the chord direction w.r.t. the gripper's (x, y) (rad/m)
    yaw_limit: Any  # (k_yaw,) the yaw-deviation bound (rad; huge = inactive)
    keepout_centre: Any  # (d, k) the bases' axis points c_b
    keepout_dir: Any  # (d, k·k) m_ab, unit direction c_b → p_a0 (arm-major pairs)
    keepout_radius: Any  # () the keep-out radius (m; hugely negative = inactive)
    cone_dot: Any  # (k_cone,) s_aᵀz_a0 now
    cone_grad: Any  # (3, k_cone) z_a0 × s_a
    sep_dir: Any  # (d, k − 1) e, horizontal unit direction base a → base a + 1
    sep_centre: Any  # (d, k − 1) c, their midpoint

    @staticmethod
    def shapes(N: int, layout: ControlLayout) -> dict[str, tuple[int, ...]]:
        """Each field's shape (a matrix is packed column-major)."""
        d, n_u, k = layout.d, layout.n_u, layout.n_arms
        n_x = N * d
        n_yaw = sum(a.yaw_only for a in layout.arms)
        n_cone = sum(a.tilts for a in layout.arms)
        return {"keypoints": (n_x,), "target": (n_x,), "f0": (n_x,), "jacobian": (n_x, n_u), "u_ref": (n_u,),
                "u_prev": (n_u,), "weights": (N,), "grippers": (d, k), "clip": (d,), "chord_dir": (d,),
                "yaw_dev0": (n_yaw,), "chord_grad": (2, n_yaw), "yaw_limit": (n_yaw,), "keepout_centre": (d, k),
                "keepout_dir": (d, k * k), "keepout_radius": (), "cone_dot": (n_cone,), "cone_grad": (3, n_cone),
                "sep_dir": (d, k - 1), "sep_centre": (d, k - 1)}


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """v / |v|; ``fallback`` for a (near) zero v; NaN for a non-finite v (then the input check rejects the tick)."""
    if not np.isfinite(v).all():
        return np.full(v.shape, np.nan)
    n = math.sqrt(float(v @ v))
    return v / n if n > 1e-9 else fallback


class _Rows:
    """Constraint rows g(z) with their (symbolic) bounds, grouped by constraint, and the count of relaxed bounds."""

    def __init__(self) -> None:
        self.g: list[Any] = []
        self.lo: list[Any] = []
        self.hi: list[Any] = []
        self.relaxed: list[Any] = []

    def add(self, expr: Any, lo: Any, hi: Any, *relaxed: Any) -> None:
        self.g.append(expr)
        self.lo.append(lo)
        self.hi.append(hi)
        self.relaxed.extend(relaxed)


class LinearizedMPC(CondensedMPC):
    """The QP of the module docstring, built once for N keypoints and a control layout.

    ``layout`` (None: one arm moving in ``dim`` axes with n_u components, `ControlLayout.one_arm`); ``dim`` and ``n_u``
    must match it. workspace_min_m / workspace_max_m: the grippers' boxes, (d,) for every arm or (k, d) (None: the
    config's). `solve(...)` per tick; never raises (statuses instead). Construction raises `ConfigError` for
    inconsistent sizes.
    """

    def __init__(self, config: MPCConfig, n_keypoints: int, dim: int, n_u: int, fiber_length_m: float,
                 layout: ControlLayout | None = None, workspace_min_m: np.ndarray | None = None,
                 workspace_max_m: np.ndarray | None = None) -> None:
        layout = ControlLayout.one_arm(dim, n_u) if layout is None else layout
        if n_keypoints < 2 or (layout.d, layout.n_u) != (dim, n_u):
            raise ConfigError(f"mpc: need n_keypoints >= 2 and dim, n_u of the control layout ({layout.d}, {layout.n_u}); "
                              f"got N={n_keypoints}, d={dim}, n_u={n_u}")
        if not fiber_length_m > 0:
            raise ConfigError(f"mpc: fiber_length_m must be > 0, got {fiber_length_m}")
        self.config = config
        self.layout = layout
        self.N, self.d, self.n_u, self.H = n_keypoints, dim, n_u, config.horizon
        self.n_x = n_keypoints * dim
        self.dt = config.dt_s
        self.fiber_length_m = float(fiber_length_m)
        self.ws_lo, self.ws_hi = self._boxes(workspace_min_m, workspace_max_m)
        self._init_bounds()
        self._build()
        self._setup_solver()

    def _per_input(self, values: list[float], name: str) -> np.ndarray:
        """A per-input config list as (n_u,): one value for all, one per component of an arm (every arm alike), or n_u."""
        sizes = {len(a.components) for a in self.layout.arms}
        if len(sizes) == 1 and len(values) == sizes.pop() and len(values) not in (1, self.n_u):
            return np.tile(np.asarray(values, dtype=float), self.layout.n_arms)
        if len(values) in (1, self.n_u):
            return super()._per_input(values, name)
        arm = self.layout.arms[0].components
        every_arm = f", {len(arm)} (one per twist component {', '.join(arm)}, for every arm)" if len(arm) != self.n_u else ""
        raise ConfigError(f"mpc config: field '{name}': expected 1{every_arm} or {self.n_u} values (one per control input), "
                          f"got {len(values)}")

    def _boxes(self, lo_given: np.ndarray | None, hi_given: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The (k, d) workspace boxes, the z lower bound raised to min_height_m (3D)."""
        k, d = self.layout.n_arms, self.d
        boxes = []
        for name, given in (("workspace_min_m", lo_given), ("workspace_max_m", hi_given)):
            b = np.asarray(getattr(self.config, name) if given is None else given, dtype=float)
            b = np.tile(b, (k, 1)) if b.ndim == 1 else b
            if b.shape != (k, d):
                raise ConfigError(f"mpc config: field '{name}': expected {d} values (one per axis) or {k} rows of them "
                                  f"(one per arm), got shape {list(b.shape)}")
            boxes.append(b.copy())
        lo, hi = boxes
        lo[:, 2:] = np.maximum(lo[:, 2:], self.config.min_height_m)  # the axes beyond the table's plane: above the table
        if not np.all(hi > lo):
            raise ConfigError(f"mpc: workspace boxes need max > min in every axis (min_height_m {self.config.min_height_m} m "
                              f"raises z), got {lo.tolist()} / {hi.tolist()}")
        return lo, hi

    # --- build (once) ----------------------------------------------------------------------------------------
    def _build(self) -> None:
        N, H, dt = self.N, self.H, self.dt
        cfg, layout = self.config, self.layout
        arms, k = layout.arms, layout.n_arms
        shapes = QPParams.shapes(N, layout)
        sym = QPParams(**{f: ca.SX.sym(f, *shape) for f, shape in shapes.items()})
        up = sym.u_prev
        sums = cfg.formulation == "sums"
        if sums:  # decision variables s_k = Σ_{j≤k} u(j); the controls are their differences
            Z = ca.SX.sym("S", self.n_u, H)
            U = ca.horzcat(Z[:, 0], Z[:, 1:] - Z[:, :-1])
        else:
            Z = U = ca.SX.sym("U", self.n_u, H)
        cost = self._horizon_cost(U, sym.keypoints, sym.target, sym.f0, sym.jacobian, sym.u_ref, up, sym.weights,
                                  sums=Z if sums else None)

        p0 = [sym.grippers[:, a] for a in range(k)]
        reach = [reachable(p0[a], up[arm.linear], self.u_max[arm.linear], self.du_max[arm.linear], H, dt)
                 for a, arm in enumerate(arms)]
        yaw_arms = [a for a, arm in enumerate(arms) if arm.yaw_only]
        cone_arms = [a for a, arm in enumerate(arms) if arm.tilts]
        reach_w = {a: reachable(ca.SX.zeros(3), up[arms[a].angular], self.u_max[arms[a].angular], self.du_max[arms[a].angular], H, dt)
                   for a in cone_arms}
        # The fiber's first end: the clip (fixed), or arm 0 when both ends are held; its last end: the last arm.
        first = None if layout.n_clipped == 0 else sym.clip
        n = sym.chord_dir
        r_max, d_min = cfg.overstretch_fraction * self.fiber_length_m, cfg.min_distance_m
        pairs = [(a, b) for a in range(k) for b in range(k)]
        r_keep = sym.keepout_radius
        sep = cfg.arm_separation_m if k > 1 else None

        def other_end(P: list) -> Any:
            return P[0] if first is None else first

        dist_first = other_end(p0)
        dist_lo_best = dist_hi_best = ca.dot(n, p0[-1] - dist_first)
        ko_best = [ca.dot(sym.keepout_dir[:, i], p0[a] - sym.keepout_centre[:, b]) for i, (a, b) in enumerate(pairs)]
        cone_best = {a: ca.SX(0.0) for a in cone_arms}
        w_lo = {a: up[arms[a].angular][0] for a in yaw_arms}
        w_hi = dict(w_lo)
        dev_lo = {a: sym.yaw_dev0[j] for j, a in enumerate(yaw_arms)}
        dev_hi = dict(dev_lo)
        sep_best = [(ca.dot(sym.sep_dir[:, a], p0[a] - sym.sep_centre[:, a]), ca.dot(sym.sep_dir[:, a], p0[a + 1] - sym.sep_centre[:, a]))
                    for a in range(k - 1)] if sep is not None else []

        P, th = list(p0), [ca.SX.zeros(3) for _ in range(k)]
        ws, dist, yaw, cone, ko, between = _Rows(), _Rows(), _Rows(), _Rows(), _Rows(), _Rows()
        for step in range(H):
            rp = [next(it) for it in reach]  # (v_lo, v_hi, p_lo, p_hi) per arm
            for a, arm in enumerate(arms):
                if sums:  # p_a(k+1) = p_a0 + dt·s_k: one variable per row
                    P[a] = p0[a] + dt * Z[arm.linear, step]
                else:
                    P[a] = P[a] + dt * U[arm.linear, step]
                v_lo, v_hi, p_lo, p_hi = rp[a]
                lo_b = ca.fmin(ca.DM(self.ws_lo[a]), p_hi - RELAX_MARGIN_M)
                hi_b = ca.fmax(ca.DM(self.ws_hi[a]), p_lo + RELAX_MARGIN_M)
                ws.add(P[a], lo_b, hi_b, ca.sum1(lo_b < ca.DM(self.ws_lo[a])) + ca.sum1(hi_b > ca.DM(self.ws_hi[a])))
            # distance between the fiber's ends along the chord: its rate within [v_last_lo − v_first_hi, v_last_hi − v_first_lo]
            dv_lo, dv_hi = rp[-1][0], rp[-1][1]
            if first is None:
                dv_lo, dv_hi = dv_lo - rp[0][1], dv_hi - rp[0][0]
            dist_lo_best = dist_lo_best + dt * lowest_rate(n, dv_lo, dv_hi)
            hi_d = ca.fmax(r_max, dist_lo_best + RELAX_MARGIN_M)
            if d_min is None:
                dist.add(ca.dot(n, P[-1] - other_end(P)), -ca.inf, hi_d, hi_d > r_max)
            else:
                dist_hi_best = dist_hi_best + dt * highest_rate(n, dv_lo, dv_hi)
                lo_d = ca.fmin(d_min, dist_hi_best - RELAX_MARGIN_M)
                dist.add(ca.dot(n, P[-1] - other_end(P)), lo_d, hi_d, lo_d < d_min, hi_d > r_max)
            for j, a in enumerate(yaw_arms):  # yaw(k) − chord(p(k)), linearised
                iw = arms[a].angular.start
                turn = dt * Z[iw, step] if sums else dt * ca.sum1(U[iw, : step + 1].T)
                grad, lim = sym.chord_grad[:, j], sym.yaw_limit[j]
                w_hi[a] = ca.fmin(w_hi[a] + self.du_max[iw], self.u_max[iw])
                w_lo[a] = ca.fmax(w_lo[a] - self.du_max[iw], -self.u_max[iw])
                v_hi2, v_lo2 = rp[a][1][:2], rp[a][0][:2]
                dev_hi[a] = dev_hi[a] + dt * (w_hi[a] - ca.sum1(ca.fmin(grad * v_hi2, grad * v_lo2)))
                dev_lo[a] = dev_lo[a] + dt * (w_lo[a] - ca.sum1(ca.fmax(grad * v_hi2, grad * v_lo2)))
                lo_y, hi_y = ca.fmin(-lim, dev_hi[a] - RELAX_MARGIN_RAD), ca.fmax(lim, dev_lo[a] + RELAX_MARGIN_RAD)
                yaw.add(sym.yaw_dev0[j] + turn - ca.dot(grad, P[a][:2] - p0[a][:2]), lo_y, hi_y, lo_y < -lim, hi_y > lim)
            for j, a in enumerate(cone_arms):  # the largest reachable (z_a0 × s_a)ᵀθ relaxes the lower bound cos α − s_aᵀz_a0
                rw = next(reach_w[a])
                th[a] = dt * Z[arms[a].angular, step] if sums else th[a] + dt * U[arms[a].angular, step]
                grad = sym.cone_grad[:, j]
                cone_best[a] = cone_best[a] + dt * highest_rate(grad, rw[0], rw[1])
                lo_c = math.cos(cfg.cone_half_angle_rad) - sym.cone_dot[j]
                cone.add(ca.dot(grad, th[a]), ca.fmin(lo_c, cone_best[a] - RELAX_MARGIN_RAD), ca.inf, cone_best[a] - RELAX_MARGIN_RAD < lo_c)
            for i, (a, b) in enumerate(pairs):
                m, c = sym.keepout_dir[:, i], sym.keepout_centre[:, b]
                ko_best[i] = ko_best[i] + dt * highest_rate(m, rp[a][0], rp[a][1])
                lo_k = ca.fmin(r_keep, ko_best[i] - RELAX_MARGIN_M)
                ko.add(ca.dot(m, P[a] - c), lo_k, ca.inf, lo_k < r_keep)
            for a, (best_a, best_b) in enumerate(sep_best):
                e, c = sym.sep_dir[:, a], sym.sep_centre[:, a]
                best_a = best_a + dt * lowest_rate(e, rp[a][0], rp[a][1])
                best_b = best_b + dt * highest_rate(e, rp[a + 1][0], rp[a + 1][1])
                sep_best[a] = (best_a, best_b)
                hi_s, lo_s = ca.fmax(-sep, best_a + RELAX_MARGIN_M), ca.fmin(sep, best_b - RELAX_MARGIN_M)
                between.add(ca.dot(e, P[a] - c), -ca.inf, hi_s, hi_s > -sep)
                between.add(ca.dot(e, P[a + 1] - c), lo_s, ca.inf, lo_s < sep)

        in_rows, in_lo, in_hi, _ = self._input_rows(U, up)
        groups = (ws, dist, yaw, cone, ko, between)
        g = ca.vertcat(in_rows, *[r for grp in groups for r in grp.g])
        lbg = ca.vertcat(in_lo, *[r for grp in groups for r in grp.lo])
        ubg = ca.vertcat(in_hi, *[r for grp in groups for r in grp.hi])
        n_relaxed = ca.sum1(ca.vertcat(*[r for grp in groups for r in grp.relaxed]))
        self._compile(sym, [int(np.prod(shapes[name])) for name in QPParams.names()], U, cost, g, lbg, ubg, n_relaxed, ca.vec(Z))

    # --- per tick ----------------------------------------------------------------------------------------------
    def _controls(self, x: np.ndarray) -> np.ndarray:
        if self.config.formulation == "condensed":
            return super()._controls(x)
        return np.diff(x.reshape(self.H, self.n_u), axis=0, prepend=0.0)  # u(k) = s_k − s_{k−1}, s_{−1} = 0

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
        gripper_yaw_rad: float | np.ndarray | None = None,
        keepout_center_m: np.ndarray | None = None,
        keepout_radius_m: float | None = None,
        tool_axes: np.ndarray | None = None,
        start_axes: np.ndarray | None = None,
    ) -> MPCSolution:
        """Plan from the current keypoints; never raises.

        keypoints, target: (N, d) m (or (N·d,)), table frame, in the fiber's order (the clip first, or arm 0's gripper);
        f0: (N, d) or (N·d,) m/s; J: (N·d, n_u); u_ref: (n_u,) the control the model was linearised at; u_prev: (n_u,)
        the control applied last tick; keypoint_weights: (N,) ≥ 0 (default: config.keypoint_weight each);
        gripper_m: (k, d) (one arm: or (d,)) the grippers' positions (default: the held ends' keypoints); clip_m: (d,)
        the clipped end (default: the first keypoint); gripper_yaw_rad: the yaws about table z (rad) of the arms that
        turn about the vertical alone (one value, or one per such arm) — given, the yaw-deviation bound is enforced,
        else it is inactive; keepout_center_m: (k, d) (one arm: or (d,)) the arms' base axis points and
        keepout_radius_m: the disk each gripper keeps out of, and the separating plane's bases (else inactive);
        tool_axes, start_axes: (k, 3) the tool axes (TCP z, table frame) now and at the start, for the arms whose tool
        tilts (else the cone is inactive).
        """
        t0 = time.perf_counter()
        N, d, k = self.N, self.d, self.layout.n_arms
        arms = self.layout.arms

        def parse(X0: np.ndarray) -> tuple[np.ndarray, ...]:
            X = X0.reshape(N, d)
            held = X[[0, -1][self.layout.n_clipped :]] if gripper_m is None else np.asarray(gripper_m, dtype=float).reshape(k, d)
            clip = X[0] if clip_m is None else np.asarray(clip_m, dtype=float).reshape(d)
            bases = None if keepout_center_m is None else np.asarray(keepout_center_m, dtype=float).reshape(k, -1)[:, :d]
            axes = [None if v is None else np.asarray(v, dtype=float).reshape(k, 3) for v in (tool_axes, start_axes)]
            yaws = None if gripper_yaw_rad is None else np.asarray(gripper_yaw_rad, dtype=float).reshape(-1)
            return held, clip, bases, *axes, yaws

        try:
            (X0, Xs, f, Jm, ur, up, w), (P0, c, B, Z, Zs, yaws) = self._model_inputs(keypoints, target, f0, J, u_ref, u_prev,
                                                                                     keypoint_weights, parse)
        except InvalidInput as err:
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, str(err))
        e0 = np.eye(d)[0]
        first = P0[0] if self.layout.n_clipped == 0 else c
        radial = P0[-1] - first
        dist = math.sqrt(float(radial @ radial)) if np.isfinite(radial).all() else float("nan")
        n = radial / dist if dist > 1e-9 else e0
        yaw_arms = [a for a, arm in enumerate(arms) if arm.yaw_only]
        dev0, gchord, yaw_lim = np.zeros(len(yaw_arms)), np.zeros((2, len(yaw_arms))), np.full(len(yaw_arms), _YAW_INACTIVE)
        for j, a in enumerate(yaw_arms):
            r_xy = (P0[a] - (first if a == k - 1 else P0[-1]))[:2]  # from the fiber's other end to this gripper
            r2 = float(r_xy @ r_xy)
            if yaws is not None and r2 > 1e-12:
                chord = math.atan2(float(r_xy[1]), float(r_xy[0]))
                dev0[j] = (float(yaws[min(j, yaws.size - 1)]) - chord + math.pi) % (2.0 * math.pi) - math.pi
                gchord[:, j] = (-float(r_xy[1]) / r2, float(r_xy[0]) / r2)
                yaw_lim[j] = self.config.yaw_deviation_max_rad
        horiz = np.array([1.0, 1.0, 0.0])[:d]
        if B is None or keepout_radius_m is None:
            kc, kdirs, kr = np.zeros((k, d)), np.tile(e0, (k * k, 1)), _KEEPOUT_INACTIVE
        else:
            kc, kr = B, float(keepout_radius_m)
            kdirs = np.array([_unit((P0[a] - B[b]) * horiz, e0) for a in range(k) for b in range(k)])
        cone_arms = [a for a, arm in enumerate(arms) if arm.tilts]
        if Z is None or Zs is None:
            cone_dot, cone_grad = np.ones(len(cone_arms)), np.zeros((len(cone_arms), 3))
        else:
            Zn = np.array([_unit(Z[a], _DOWN) for a in cone_arms]).reshape(-1, 3)
            Zsn = np.array([_unit(Zs[a], _DOWN) for a in cone_arms]).reshape(-1, 3)
            cone_dot, cone_grad = np.einsum("ij,ij->i", Zsn, Zn), np.cross(Zn, Zsn)
        if self.config.arm_separation_m is not None and k > 1 and B is None:
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, "the separating plane needs the arms' bases (keepout_center_m)")
        bases = np.zeros((k, d)) if B is None else B
        sep_dir = np.array([_unit((bases[a + 1] - bases[a]) * horiz, e0) for a in range(k - 1)]).reshape(-1, d)
        sep_centre = np.array([0.5 * (bases[a] + bases[a + 1]) for a in range(k - 1)]).reshape(-1, d)
        numbers = QPParams(keypoints=X0, target=Xs, f0=f, jacobian=Jm, u_ref=ur, u_prev=up, weights=w, grippers=P0.T, clip=c,
                           chord_dir=n, yaw_dev0=dev0, chord_grad=gchord, yaw_limit=yaw_lim, keepout_centre=kc.T,
                           keepout_dir=kdirs.T, keepout_radius=kr, cone_dot=cone_dot, cone_grad=cone_grad.T,
                           sep_dir=sep_dir.T, sep_centre=sep_centre.T)
        if not self._pack(numbers):
            return self._fallback(t0, MPCStatus.INVALID_INPUT, u_prev, "non-finite input")
        return self._run(t0, up, X0, f, ur, Jm)
