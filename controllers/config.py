"""Configs of the controllers: the linearised MPC and the twist → joint motion generator (SI units).

Shipped values: configs/controllers/mpc.yaml (mpc_dual.yaml for the two-arm cell), motion.yaml, and the online model
sources' settings online_learning.yaml (online_learning_dual.yaml) and gnn_online_residual.yaml.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from coiler.core.config import StrictModel, config_root, load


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


class MPCInputs(StrictModel):
    """What every keypoint MPC shares: horizon, step, cost weights and the bounds on the control and its rate.

    Per-input lists are broadcast by the MPC: one value for every input, or one per input (the two-arm MPC also takes
    one per twist component, used for both arms). Defaults are the planar (n_u = 3: vx, vy m/s, ωz rad/s) ones.
    """

    horizon: int = Field(default=10, ge=1, le=100, description="prediction horizon H (steps)")
    dt_s: float = Field(default=0.1, gt=0.0, description="MPC step (s): the 10 Hz loop period")
    keypoint_weight: float = Field(default=1.0, gt=0.0, description="default per-keypoint position-error weight (1/m² scale); tasks may override per keypoint")
    terminal_weight: float = Field(default=5.0, ge=0.0, description="factor on the keypoint weights at the last step k = H")
    effort_weight: list[float] = Field(default=[0.02, 0.02, 0.002], description="R: diagonal weight on u(k)² (per input)")
    rate_weight: list[float] = Field(default=[0.2, 0.2, 0.02], description="S: diagonal weight on (u(k) − u(k−1))², incl. u(0) − u_prev")
    twist_max: list[float] = Field(default=[0.08, 0.08, 0.6], description="|u_i| bound (m/s, rad/s)")
    accel_max: list[float] = Field(default=[0.4, 0.4, 3.0], description="|u_i(k) − u_i(k−1)| / dt bound (m/s², rad/s²)")

    @model_validator(mode="after")
    def _check_inputs(self) -> MPCInputs:
        for name in ("twist_max", "accel_max"):
            if any(v <= 0 for v in getattr(self, name)):
                raise ValueError(f"{name}: every entry must be > 0")
        for name in ("effort_weight", "rate_weight"):
            if any(v < 0 for v in getattr(self, name)):
                raise ValueError(f"{name}: every entry must be >= 0")
        return self


class MPCConfig(MPCInputs):
    """Linearised keypoint MPC (paper §4: predictor linearised each tick, quadratic cost, linear constraints).

    Control u (n_u,): the gripper twist in the table frame; its first d entries are the gripper's linear velocity
    (planar: vx, vy m/s, then ωz rad/s). Bounds below are given for the planar (n_u = 3) case and broadcast: a
    list of length n_u, or one value for every input.
    """

    workspace_min_m: list[float] = Field(default=[-0.65, 0.0], description="gripper position box, lower corner (d values, table frame, m)")
    workspace_max_m: list[float] = Field(default=[0.65, 0.65], description="gripper position box, upper corner (d values, table frame, m)")
    overstretch_fraction: float = Field(default=0.97, gt=0.0, le=1.0, description="|gripper − clip| ≤ fraction · fiber length, as the tangent half-plane along the current clip→gripper direction (re-linearised each tick): one tick of sideways motion at the bound reaches √(r² + (|v_max|·dt)²), which must stay below the loop's overstretch stop (checked when a trial is set up)")
    yaw_deviation_max_rad: float = Field(default=2.0, gt=0.0, le=3.1, description="|gripper yaw − clip→gripper chord direction| bound (rad), linearised; active when the caller passes the gripper yaw. Keeps the plan where the predictors were trained (their data: within ±1.2 rad synthetic, ±1.8 rad rig) and the wrist from winding up")
    min_height_m: float = Field(default=0.005, description="gripper height above the table (3D tasks only; inactive for d = 2)")
    cost_scale: float = Field(default=100.0, gt=0.0, description="the whole cost is multiplied by this inside the QP (numerical conditioning for OSQP's absolute tolerances; the reported cost is unscaled)")
    base_keepout_radius_m: float = Field(default=0.30, ge=0.0, le=2.0, description="the gripper keeps this far from the robot base axis (its singular region; inactive when the target gives no centre)")
    osqp: OSQPSettings = Field(default_factory=OSQPSettings)

    @model_validator(mode="after")
    def _check(self) -> MPCConfig:
        if len(self.workspace_min_m) != len(self.workspace_max_m):
            raise ValueError("workspace_min_m and workspace_max_m must have the same length")
        if any(hi <= lo for lo, hi in zip(self.workspace_min_m, self.workspace_max_m)):
            raise ValueError("workspace_max_m must be > workspace_min_m in every axis")
        return self


_LIN_ANG = "6 values (vx, vy, vz m/s, ωx, ωy, ωz rad/s) used for both arms, 12 (arm 0's, then arm 1's), or 1 for all"


def _box(name: str, rows: list[list[float]]) -> None:
    if len(rows) != 2 or any(len(r) != 3 for r in rows):
        raise ValueError(f"{name}: expected 2 rows (arm 0, arm 1) of 3 values (x, y, z m)")


class DualMPCConfig(MPCInputs):
    """The two-arm cell's linearised keypoint MPC (`controllers.dual_mpc.DualArmMPC`): u (12,) = [arm 0 twist, arm 1 twist].

    Per-input lists: """ + _LIN_ANG + """. The constraints' geometry (bases, start orientations) comes with the target.
    """

    effort_weight: list[float] = Field(default=[0.02, 0.02, 0.02, 0.002, 0.002, 0.002], description="R: weight on u(k)² per twist component; " + _LIN_ANG)
    rate_weight: list[float] = Field(default=[0.2, 0.2, 0.2, 0.02, 0.02, 0.02], description="S: weight on (u(k) − u(k−1))² per twist component")
    twist_max: list[float] = Field(default=[0.08, 0.08, 0.08, 0.6, 0.6, 0.6], description="|u_i| bound (m/s, rad/s)")
    accel_max: list[float] = Field(default=[0.4, 0.4, 0.4, 3.0, 3.0, 3.0], description="|u_i(k) − u_i(k−1)| / dt bound (m/s², rad/s²)")
    workspace_min_m: list[list[float]] = Field(default=[[-0.55, -0.20, 0.0], [-0.55, -0.20, 0.0]], description="per-arm TCP box, lower corner (arm 0, arm 1; x, y, z m, table frame); targets may override")
    workspace_max_m: list[list[float]] = Field(default=[[0.55, 0.80, 0.70], [0.55, 0.80, 0.70]], description="per-arm TCP box, upper corner")
    min_height_m: float = Field(default=0.02, ge=0.0, le=1.0, description="both TCPs stay this high above the table (m): raises the boxes' z lower bound")
    overstretch_fraction: float = Field(default=0.97, gt=0.0, le=1.0, description="gripper-to-gripper distance ≤ fraction · fiber length, as the half-plane along the current chord (re-linearised each tick)")
    min_distance_m: float = Field(default=0.10, ge=0.0, description="gripper-to-gripper distance along the current chord ≥ this (m): the tools keep clear of each other (a conservative linearisation: the distance is ≥ its chord component)")
    cone_half_angle_rad: float = Field(default=0.8, gt=0.0, lt=3.1, description="each tool axis (TCP z) stays within this angle of its start direction (rad), linearised about the current axis each tick")
    base_keepout_radius_m: float = Field(default=0.30, ge=0.0, le=2.0, description="both TCPs keep this far (horizontally) from both robots' base axes (the shoulder/wrist singular region and the other arm's base)")
    arm_separation_m: float = Field(default=0.02, ge=-1.0, le=1.0, description="each TCP stays this far on its own arm's side of the plane midway between the bases, normal to the base-to-base line (m; negative lets the TCPs cross it by that much)")
    cost_scale: float = Field(default=100.0, gt=0.0, description="the whole cost is multiplied by this inside the QP (conditioning for OSQP's absolute tolerances; the reported cost is unscaled)")
    formulation: Literal["sums", "condensed"] = Field(default="sums", description="QP decision variables: 'sums' (the running sums s_k = Σ_{j≤k} u(j): block-diagonal tracking Hessian, every row sparse; the same optimum) or 'condensed' (the controls u(k): dense Hessian, the former form)")
    osqp: OSQPSettings = Field(default_factory=OSQPSettings)

    @model_validator(mode="after")
    def _check(self) -> DualMPCConfig:
        for name in ("effort_weight", "rate_weight", "twist_max", "accel_max"):
            if len(getattr(self, name)) not in (1, 6, 12):
                raise ValueError(f"{name}: expected {_LIN_ANG}")
        _box("workspace_min_m", self.workspace_min_m)
        _box("workspace_max_m", self.workspace_max_m)
        if any(hi <= lo for a, b in zip(self.workspace_min_m, self.workspace_max_m) for lo, hi in zip(a, b)):
            raise ValueError("workspace_max_m must be > workspace_min_m in every axis of both arms")
        return self


def load_dual_mpc_config(configs_dir: Path | None = None, realtime: bool = True) -> DualMPCConfig:
    """configs/controllers/mpc_dual.yaml (of ``configs_dir``, default the shipped configs); realtime=False (headless
    lockstep trials): no wall-time cap on a QP solve, as for the planar MPC."""
    cfg = load(DualMPCConfig, (configs_dir or config_root()) / "controllers" / "mpc_dual.yaml")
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
