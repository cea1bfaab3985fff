"""Configs of the controllers: the linearised MPC and the twist → joint motion generator (SI units).

Shipped values: configs/controllers/mpc.yaml (mpc_dual.yaml for the two-arm cell: one `MPCConfig` schema), motion.yaml, and the online model
sources' settings online_learning.yaml (online_learning_dual.yaml) and gnn_online_residual.yaml.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load
from controllers.layout import ControlLayout


class OSQPSettings(StrictModel):
    """Settings handed to OSQP (see osqp.org/docs). Polishing stays off: it prints to stdout on every solve."""

    eps_abs: float = Field(default=1e-5, gt=0.0, description="absolute primal/dual residual tolerance")
    eps_rel: float = Field(default=1e-5, gt=0.0, description="relative residual tolerance")
    max_iter: int = Field(default=2000, ge=10, le=1_000_000, description="ADMM iteration cap, [10, 1e6]; hitting it is a 'failed' solve")
    time_limit_s: float = Field(default=0.02, ge=0.0, description="wall-time cap of one solve (s); hitting it is a 'timeout'; 0 = none")
    rho: float = Field(default=0.1, gt=0.0, description="initial ADMM step size")
    adaptive_rho: bool = Field(default=True, description="let OSQP adapt rho")
    adaptive_rho_interval: int = Field(default=25, ge=1, description="iterations between rho adaptations. Never 0 (OSQP's 'automatic'): that derives the interval from the measured setup time, so the same problem takes different iterates under different machine load")
    check_termination: int = Field(default=5, ge=1, description="check the stopping criteria every this many iterations (OSQP default 25)")
    scaling: int = Field(default=10, ge=0, le=100, description="Ruiz equilibration iterations of the problem data, [0, 100] (OSQP's default 10)")


class MPCConfig(StrictModel):
    """Linearised keypoint MPC (paper §4: predictor linearised each tick, quadratic cost, linear constraints) of every
    cell (`controllers.mpc.LinearizedMPC`); the cell's control layout (`controllers.layout.ControlLayout`) says what u is.

    Per-input lists (twist and rate bounds, weights) are broadcast: one value for every input, one per component of an
    arm (used for every arm), or one per input (n_u). Defaults are the planar cell's (one arm: vx, vy m/s, ωz rad/s);
    configs/controllers/mpc.yaml (planar) and mpc_dual.yaml (two arms) are the shipped settings. A constraint acts
    where the layout gives it something to act on: the yaw bound on an arm turning about the vertical alone, the cone
    on an arm whose tool tilts, the minimum distance and the separating plane between two arms.
    """

    horizon: int = Field(default=10, ge=1, le=100, description="prediction horizon H (steps)")
    dt_s: float = Field(default=0.1, gt=0.0, description="MPC step (s): the 10 Hz loop period")
    keypoint_weight: float = Field(default=1.0, gt=0.0, description="default per-keypoint position-error weight (1/m² scale); tasks may override per keypoint")
    terminal_weight: float = Field(default=5.0, ge=0.0, description="factor on the keypoint weights at the last step k = H")
    effort_weight: list[float] = Field(default=[0.02, 0.02, 0.002], description="R: diagonal weight on u(k)² (per input). It holds the plan back from every sustained motion: a large angular entry stalls a rotation the model believes weak")
    rate_weight: list[float] = Field(default=[0.2, 0.2, 0.02], description="S: diagonal weight on (u(k) − u(k−1))², incl. u(0) − u_prev: it damps changes of the twist (chatter) and costs nothing for a steady rotation")
    end_twist_weight: list[float] = Field(default=[0.0], description="R_end: weight on the plan's last twist u(H−1)² (per input): the plan ends at rest. With a small effort weight a steady rotation is no longer held back, and without this the plan would coast on past the target beyond its horizon (overshoot, measured on a linear plant and the two-arm tuning tasks); 0: no term")
    twist_max: list[float] = Field(default=[0.08, 0.08, 0.6], description="|u_i| bound (m/s, rad/s)")
    accel_max: list[float] = Field(default=[0.4, 0.4, 3.0], description="|u_i(k) − u_i(k−1)| / dt bound (m/s², rad/s²)")
    workspace_min_m: list[float] | list[list[float]] = Field(default=[-0.65, 0.0], description="gripper position box, lower corner (table frame, m): d values for every arm, or one row of d values per arm; a target may give its own")
    workspace_max_m: list[float] | list[list[float]] = Field(default=[0.65, 0.65], description="gripper position box, upper corner (as workspace_min_m)")
    min_height_m: float = Field(default=0.005, ge=0.0, le=1.0, description="grippers moving in 3D stay this high above the table (m): raises the boxes' z lower bound (no effect in the plane)")
    overstretch_fraction: float = Field(default=0.97, gt=0.0, le=1.0, description="distance between the fiber's ends (clip to gripper, or gripper to gripper) ≤ fraction · fiber length, as the tangent half-plane along the current chord (re-linearised each tick): one tick of sideways motion at the bound reaches √(r² + (|v_max|·dt)²), which must stay below the loop's overstretch stop (checked when a trial is set up)")
    min_distance_m: float | None = Field(default=None, ge=0.0, description="with two arms: gripper-to-gripper distance along the current chord ≥ this (m): the tools keep clear of each other (conservative: the distance is ≥ its chord component); null: no lower bound")
    yaw_deviation_max_rad: float = Field(default=2.0, gt=0.0, le=3.1, description="|gripper yaw − chord direction| bound (rad), linearised, for an arm that turns about the vertical alone; active when the caller passes the gripper yaw. Keeps the plan where the predictors were trained (planar data: within ±1.2 rad synthetic, ±1.8 rad rig) and the wrist from winding up")
    cone_half_angle_rad: float = Field(default=0.8, gt=0.0, lt=3.1, description="for an arm whose tool tilts: the tool axis (TCP z) stays within this angle of its start direction (rad), linearised about the current axis each tick; active when the caller passes the tool axes")
    base_keepout_radius_m: float = Field(default=0.30, ge=0.0, le=2.0, description="every gripper keeps this far (horizontally) from every arm's base axis (the shoulder/wrist singular region, and another arm's base); active when the caller passes the bases")
    arm_separation_m: float | None = Field(default=None, ge=-1.0, le=1.0, description="with two arms: each TCP stays this far on its own arm's side of the plane midway between the bases, normal to the base-to-base line (m; negative lets the TCPs cross it by that much); null: no plane")
    cost_scale: float = Field(default=100.0, gt=0.0, description="the whole cost is multiplied by this inside the QP (numerical conditioning for OSQP's absolute tolerances; the reported cost is unscaled)")
    formulation: Literal["sums", "condensed"] = Field(default="condensed", description="QP decision variables: 'condensed' (the controls u(k)) or 'sums' (the running sums s_k = Σ_{j≤k} u(j): block-diagonal tracking Hessian, every row sparse; the same optimum, less work per ADMM iteration when n_u is large)")
    osqp: OSQPSettings = Field(default_factory=OSQPSettings)

    @model_validator(mode="after")
    def _check(self) -> MPCConfig:
        for name in ("twist_max", "accel_max"):
            if any(v <= 0 for v in getattr(self, name)):
                raise ValueError(f"{name}: every entry must be > 0")
        for name in ("effort_weight", "rate_weight", "end_twist_weight"):
            if any(v < 0 for v in getattr(self, name)):
                raise ValueError(f"{name}: every entry must be >= 0")
        lo, hi = (np.atleast_2d(np.asarray(getattr(self, n), dtype=float)) for n in ("workspace_min_m", "workspace_max_m"))
        if lo.shape != hi.shape:
            raise ValueError("workspace_min_m and workspace_max_m must have the same shape (d values, or one row of d per arm)")
        if np.any(hi <= lo):
            raise ValueError("workspace_max_m must be > workspace_min_m in every axis (of every arm)")
        return self

    def fits(self, layout: ControlLayout) -> bool:
        """True if this config is made for the control layout: every per-input list has 1, one arm's or n_u entries and
        the workspace boxes have the layout's dimension (one row for every arm, or one per arm)."""
        per_arm = {len(a.components) for a in layout.arms}
        sizes = {1, layout.n_u} | (per_arm if len(per_arm) == 1 else set())
        if any(len(getattr(self, n)) not in sizes for n in ("effort_weight", "rate_weight", "end_twist_weight", "twist_max", "accel_max")):
            return False
        box = np.atleast_2d(np.asarray(self.workspace_min_m, dtype=float))
        return box.shape[1] == layout.d and box.shape[0] in (1, layout.n_arms)


def load_mpc_config(name: str = "mpc", configs_dir: Path | None = None, realtime: bool = True) -> MPCConfig:
    """configs/controllers/<name>.yaml (of ``configs_dir``, default the shipped configs: ``mpc`` the planar cell's,
    ``mpc_dual`` the two-arm cell's); realtime=False (headless lockstep trials): no wall-time cap on a QP solve."""
    cfg = load(MPCConfig, (configs_dir or config_root()) / "controllers" / f"{name}.yaml")
    if not realtime:
        cfg = cfg.model_copy(update={"osqp": cfg.osqp.model_copy(update={"time_limit_s": 0.0})})
    return cfg


def _positive(name: str, values: list[float]) -> None:
    if not values or any(not v > 0 for v in values):
        raise ValueError(f"{name}: expected one value per twist component (or one for all), every entry > 0")


class OnlineLearningConfig(StrictModel):
    """The "Online learning" baseline's model source (`controllers.jacobian_sources.OnlineJacobianSource`).

    At the start it probes: each twist component in turn at +probe_twist for probe_ticks ticks, then −probe_twist as
    long (2·n_u·probe_ticks ticks in all), and fits J by least squares; then Broyden-updates it every tick.
    """

    probe_twist: list[float] = Field(default=[0.02, 0.02, 0.2], description="probe amplitude per twist component (m/s, rad/s; one value for all or n_u values); also the Broyden scale that makes them commensurate")
    probe_ticks: int = Field(default=2, ge=1, le=50, description="ticks per probe direction and sign")
    gain: float = Field(default=0.3, gt=0.0, le=1.0, description="Broyden update step after probing")
    probe_order: list[int] | None = Field(default=None, description="the order the twist components are probed in (a "
                                          "permutation of 0..n_u-1, in the twist's layout); null: 0, 1, ...")

    @model_validator(mode="after")
    def _check(self) -> OnlineLearningConfig:
        _positive("probe_twist", self.probe_twist)
        if self.probe_order is not None and sorted(self.probe_order) != list(range(len(self.probe_order))):
            raise ValueError(f"probe_order: expected a permutation of 0..n-1, got {self.probe_order}")
        return self


class ResidualConfig(StrictModel):
    """The "GNN + Online Residual" baseline's online correction ΔJ of the learned Jacobian (`ResidualSource`)."""

    twist_scale: list[float] = Field(default=[0.02, 0.02, 0.2], description="per twist component (m/s, rad/s; one value for all or n_u values): makes them commensurate in the Broyden update")
    gain: float = Field(default=0.1, gt=0.0, le=1.0, description="Broyden update step")
    min_scaled_twist: float = Field(default=0.5, ge=0.0, description="ticks whose twist / twist_scale is smaller than this are not informative: no update")
    max_ratio: float = Field(default=0.3, gt=0.0, description="‖ΔJ‖_F is kept ≤ max_ratio·‖J‖_F (unbounded it drifted on case4)")

    @model_validator(mode="after")
    def _check(self) -> ResidualConfig:
        _positive("twist_scale", self.twist_scale)
        return self


class MotionConfig(StrictModel):
    """Twist → Cartesian jerk-limited twist (Ruckig) → joint velocities (damped least squares) each servo cycle; a joint-space Ruckig as the limit filter."""

    velocity_scale: float = Field(default=0.5, gt=0.0, le=1.0, description="fraction of the UR5 joint velocity limits the generator may use")
    acceleration_scale: float = Field(default=1.0, gt=0.0, le=1.0, description="fraction of the joint acceleration limits")
    jerk_scale: float = Field(default=1.0, gt=0.0, le=1.0, description="fraction of the joint jerk limits")
    manipulability_threshold: float = Field(default=0.01, gt=0.0, description="below this √det(J Jᵀ) (m³) damping starts and the status is 'singular'")
    damping_max: float = Field(default=0.05, gt=0.0, description="damping λ at zero manipulability (Nakamura–Hanafusa: λ² = λ_max²(1 − w/w₀)²)")
    position_margin_rad: float = Field(default=0.05, ge=0.0, description="joints brake to stop this far inside their position limits (rad)")
    approach_scale: float = Field(default=0.5, gt=0.0, le=1.0, description="near a joint limit the target speed is capped to what brakes with this fraction of the accel/jerk limits")
    height_gain: float = Field(default=2.0, ge=0.0, description="planar twists: feedback gain on the TCP height error (1/s)")
    tilt_gain: float = Field(default=2.0, ge=0.0, description="planar twists: feedback gain holding the tool axis pointing down (1/s)")
    feedback_speed_max: float = Field(default=0.05, gt=0.0, description="cap on the height feedback velocity (m/s)")
    feedback_rate_max: float = Field(default=0.5, gt=0.0, description="cap on the tilt feedback angular velocity (rad/s)")
    linear_acceleration_max_m_s2: float = Field(default=1.0, gt=0.0, description="Cartesian twist shaping: |d/dt| of each linear twist component (m/s²)")
    linear_jerk_max_m_s3: float = Field(default=15.0, gt=0.0, description="Cartesian twist shaping: |d²/dt²| of each linear twist component (m/s³); with 1 m/s² a 0.04 m/s step takes ~100 ms (~52 ms lag)")
    angular_acceleration_max_rad_s2: float = Field(default=4.0, gt=0.0, description="Cartesian twist shaping: |d/dt| of each angular twist component (rad/s²)")
    angular_jerk_max_rad_s3: float = Field(default=60.0, gt=0.0, description="Cartesian twist shaping: |d²/dt²| of each angular twist component (rad/s³)")
    cartesian_synchronization: Literal["phase", "time", "none"] = Field(default="phase", description="Ruckig synchronization of the twist components (phase: the twist changes along a straight line from old to new)")
    tcp_floor_m: float = Field(default=2e-5, ge=-1.0, le=1.0, description="lowest TCP height the generator steers to, table frame (z = 0 is the table top) (m)")
    floor_zone_m: float = Field(default=2e-4, ge=0.0, le=0.1, description="height of the zone above tcp_floor_m inside which the TCP is pushed up (m)")
    floor_gain: float = Field(default=5.0, gt=0.0, le=1000.0, description="above the floor zone: the TCP's downward speed is limited to this x its height above the zone (1/s)")
    floor_push_gain: float = Field(default=20.0, gt=0.0, le=1000.0, description="inside the floor zone: the TCP is pushed up at this x its depth in the zone (1/s)")
    tcp_limit_m: float = Field(default=1e-5, ge=-1.0, le=1.0, description="hard limit: no servo command puts the TCP (forward kinematics of the commanded joints) below this height, table frame (the table top + the clearance) (m); not above tcp_floor_m")
    synchronization: Literal["phase", "time", "none"] = Field(default="time", description="joint-space Ruckig (the limit filter) DoF synchronization (time keeps the joint motion coordinated)")

    @model_validator(mode="after")
    def _check(self) -> MotionConfig:
        if self.tcp_limit_m > self.tcp_floor_m:
            raise ValueError(f"tcp_limit_m ({self.tcp_limit_m}) must not be above tcp_floor_m ({self.tcp_floor_m}): "
                             "the floor steers the TCP above the hard limit, not into it")
        return self
