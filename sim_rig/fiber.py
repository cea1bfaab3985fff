"""The fiber as a PyBullet multibody: a chain of capsules joined by spherical joints with explicit elastic torques.

Why this model: PyBullet's soft-body rope (mass-spring tube) stretched 2–45 % at rest, sank into the table and exploded
on a plane in our trials, and its only stable setting had no bending stiffness; a Featherstone
chain of rigid capsules is inextensible by construction (reduced coordinates: neighbouring segments cannot separate)
and gets its elasticity from torques we apply ourselves before every physics step:

    tau_j = -k_b * bend(rotvec_j) - k_t * twist(rotvec_j) - c_b * bend(w_rel_j) - c_t * twist(w_rel_j)

rotvec_j is the rotation vector of segment j relative to its parent (child frame), split into the part about the
child's axis (twist) and the rest (bending). This is the pseudo-rigid-body discretisation of a Kirchhoff rod with
S equal segments of length l = L/S:

- k_b = EI/l at every inner joint; at the clip the joint only represents the half segment [0, l/2] next to the clamp,
  so k_clip = 2 EI/l. With that, a tip-loaded cantilever has the exact-to-O(1/S^2) linear deflection PL^3/3EI
  (1 + 1/(2S^2)) instead of the O(1/S) error of a uniform k (derivation in the docstring of `_joint_stiffness`).
- k_t = min(GJ/l, k_b): for this fiber GJ/EI = 1/(1+nu) = 0.72, so k_t = GJ/l.
- The segments of a 1 mm fiber weigh milligrams; their rotational inertia (~1e-9 kg m^2) against k ~ 5e-3 N m/rad
  gives joint frequencies of ~2000 rad/s, far beyond what explicit torques at a few hundred Hz can integrate. The
  rotational inertia of every segment is therefore inflated until a single joint's sqrt(k/I) * dt equals
  `FiberModelConfig.joint_omega_dt` (0.125, i.e. the inertia s = 16 k / (I (0.5/dt)^2) found stable in a 240 Hz spike; 0.25
  blew up in the drag test), and the joints are damped with c = zeta * 2 sqrt(k I_eff), zeta = the fiber's
  damping_ratio (x damping_scale) x `joint_damping_gain` (0.3: less creep at rest, see the field). Statics
  (equilibria, sag, cantilever) are untouched by the inflation; the dynamics become slower (rotary inertia
  dominates), which for a fiber dragged slowly over a table with friction is the regime that matters.
- Translational mass is the real rho*A*l per segment, so gravity and Coulomb friction (mu*m*g) are exact.

Segments and rate (defaults S = 24, 120 Hz), chosen by `sim_rig.validation` (measured, see docs/cells.md):
statics are converged at any S >= 12 (cantilever within 0.1 % of L, sag within 0.25 % of L, vs the elastica); the
dynamics are not: against a fine chain (S = 30 at 960 Hz, all segments in contact) in the 30 cm drag + 20 cm
compression (`coiler validate convergence`), the largest marker error over five instants is 9.5 / 13.5 mm
(0.6 / 1.0 m) at S = 12, 5.1 / 6.9 mm at S = 16, 2.8 / 3.7 mm at S = 20, 1.4 / 1.7 mm at S = 24 (240 Hz), and
1.9 / 2.3 mm at S = 24 and 120 Hz: the rate matters less than S. 120 Hz is the default: it halves the cost per simulated second (rig bench
real-time factor 7.6 -> 14.8 for the 0.6 m fiber with the UR5, meeting the rig's >= 10 aim) for 0.5 mm more marker
error in the dynamic drag, and every test of tests/test_fiber_physics.py (cantilever, sag, drag, creep, Coulomb slide)
passes at it; 240 Hz remains available (``fiber_model.physics_hz`` in configs/rig.yaml) for the best accuracy. S is capped at 31 by PyBullet's multi-DOF joint API. The cost is
dominated by Bullet's contact rows (~2 contacts per capsule, 3 rows each, each row's Jacobian through the chain),
not by the torques here; so only every `contact_every`-th segment (3) carries a collision capsule: friction is lumped
on a third of the segments (each carries its neighbours' weight), which changed the drag result by < 0.1 mm.

World settings the fiber relies on (the rig owns the world): Bullet's default cone friction (with
``enableConeFriction=0`` a diagonal push of 1.2 mu m g sticks, measured), ~10 solver iterations, a fixed time step
equal to ``physics_dt_s``. Marker beads are separate visual bodies: call `sync_visuals()` before rendering.

Friction: Bullet multiplies the two bodies' lateral friction coefficients. The fiber's links get
mu / mu_surface, where mu_surface is the surface's coefficient (1.0 by default; `match_surface_friction` reads
it from the surface body), so the effective fiber-table coefficient equals `FiberParams.friction`.

Frames: every segment's link frame sits at its start node with +z along the segment; the link's centre of mass
is at z = l/2. With a fixed start the multibody base is the clip itself (massless, fixed), whose +z is the clamp
tangent; link j (0-based) is segment j and joint j joins it to its parent (joint 0 = clip joint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pybullet as p
from pydantic import Field, model_validator
from scipy.spatial.transform import Rotation

from coiler.core.config import StrictModel, UnitFloat
from coiler.core.errors import CoilerError
from coiler.core.geometry import frame_with_z, min_rotation, quat_matrix
from coiler.core.schemas import FiberConfig

Rgba = tuple[UnitFloat, UnitFloat, UnitFloat, UnitFloat]  # colour channels in [0, 1]


class FiberModelConfig(StrictModel):
    """How the fiber is discretised and integrated in PyBullet (numerics, not material: that is `FiberConfig`)."""

    segments: int = Field(
        default=24,
        ge=2,
        le=31,
        description="number S of equal rigid segments (capsules); <= 31: PyBullet's multi-DOF joint API overflows beyond "
        "31 spherical joints (128 position coordinates: joint states come back empty, resets write NaN; measured)",
    )
    physics_hz: float = Field(
        default=120.0, ge=30.0, le=2000.0,
        description="physics rate the model was validated at (Hz), [30, 2000]; the rig should step at this rate"
    )
    joint_omega_dt: float = Field(
        default=0.125,
        gt=0.0,
        le=0.5,
        description="target sqrt(k/I_eff)*dt of one joint; segment rotational inertia is inflated up to this (stability)",
    )
    joint_damping_gain: float = Field(
        default=0.3,
        gt=0.0,
        le=2.0,
        description="multiplies the fiber's damping ratio for the joints (relative to the inflated inertia); 0.3: with "
        "the full ratio (1) a fiber left at rest on the table after the drag test kept sliding at up to 0.45 mm/s (1.0 m, "
        "4 seeds); with 0.3 the worst of 20 seeded runs (both fibers, all segments in contact) was 0.16 mm/s (measured)",
    )
    angular_damping: float = Field(
        default=0.0, ge=0.0, le=100.0, description="Bullet's absolute angular damping of the multibody (1/s), [0, 100]; 0 = only joint damping"
    )
    linear_damping: float = Field(default=0.0, ge=0.0, le=100.0, description="Bullet's absolute linear damping of the multibody (1/s), [0, 100]")
    friction_anchor: bool = Field(
        default=True, description="Bullet friction anchors: keep sticking contacts in place (cuts creep at rest)"
    )
    collision: Literal["capsule", "sphere"] = Field(
        default="capsule",
        description="segment collision shape: 'capsule' (exact fiber surface, ~2 contacts per segment on a table) or "
        "'sphere' (one ball of the fiber radius at each segment centre: ~15-30 % cheaper steps, same drag accuracy, but "
        "a fiber at rest crept at up to 0.49 mm/s vs 0.16 for capsules, measured)",
    )
    contact_every: int = Field(
        default=3,
        ge=1,
        le=4,
        description="give every n-th segment (and the last) a collision shape; the others are carried by their "
        "neighbours through the stiff joints (at 3 their centre line dips 0.05 mm (0.6 m) to 0.14 mm (1.0 m) between "
        "contacts). Contacts dominate the step cost: 3 cut it by ~35 % with the same drag accuracy (marker error vs a "
        "fine chain 1.46 vs 1.51 mm at 0.6 m, 1.64 vs 1.63 mm at 1.0 m) and less creep at rest (worst 0.09 mm/s over "
        "12 seeded runs, measured)",
    )
    self_collision: bool = Field(
        default=False,
        description="collide non-adjacent segments with each other (off: the fiber may pass through itself; the planar "
        "cell keeps it off, the two-arm cell turns it on); needs contact_every 1: with 3 a loop pulled tight still passed "
        "through itself (measured)",
    )
    clamp_max_force_n: float = Field(
        default=0.1,
        gt=0.0,
        le=100.0,
        description="force/torque limit of the gripper clamp constraint (N, N m), (0, 100]; large values make milligram links jump",
    )
    clamp_erp: float = Field(default=0.8, gt=0.0, le=1.0, description="error reduction parameter of the gripper clamp")
    fiber_rgba: Rgba = Field(default=(0.92, 0.92, 0.85, 1.0), description="fiber colour (RGBA, 0..1)")
    marker_rgba: Rgba = Field(
        default=(1.0, 0.0, 0.0, 1.0), description="marker bead colour (RGBA, 0..1): saturated, for colour thresholding"
    )
    fiber_visual_radius_m: float = Field(
        default=0.0, ge=0.0, le=0.05, description="visual radius of the fiber capsules (m), [0, 0.05]; 0 = the true radius"
    )

    @model_validator(mode="after")
    def _check_self_collision(self) -> FiberModelConfig:
        if self.self_collision and self.contact_every != 1:
            raise ValueError("self_collision needs contact_every 1 (segments without a collision shape pass through the fiber)")
        return self


@dataclass(frozen=True)
class FiberParams:
    """The physical parameters actually simulated (after randomisation). SI units.

    marker_arclengths_m: (n_markers,) arc length from the clip of each marker, increasing; the first is 0 (clip),
    the last is the fiber length (gripper end).
    """

    length_m: float
    diameter_m: float
    mass_per_length_kg_m: float
    bending_stiffness_nm2: float  # EI, already multiplied by stiffness_scale
    torsional_stiffness_nm2: float  # GJ, already multiplied by stiffness_scale
    damping_ratio: float  # joint damping ratio, already multiplied by damping_scale
    friction: float  # effective fiber-surface Coulomb coefficient
    stiffness_scale: float
    damping_scale: float
    marker_arclengths_m: np.ndarray = field(repr=False)
    friction_scale: float = 1.0  # friction / the fiber's nominal friction (the drawn scale; 1 without randomisation)

    @property
    def n_markers(self) -> int:
        return int(self.marker_arclengths_m.shape[0])


def _params(fiber: FiberConfig, friction: float, stiffness_scale: float, damping_scale: float, arclengths: np.ndarray,
            friction_scale: float = 1.0) -> FiberParams:
    arclengths = np.asarray(arclengths, dtype=float).copy()
    arclengths.setflags(write=False)
    return FiberParams(
        length_m=fiber.length_m,
        diameter_m=fiber.diameter_m,
        mass_per_length_kg_m=fiber.mass_per_length_kg_m,
        bending_stiffness_nm2=fiber.bending_stiffness_nm2 * stiffness_scale,
        torsional_stiffness_nm2=fiber.torsional_stiffness_nm2 * stiffness_scale,
        damping_ratio=fiber.damping_ratio * damping_scale,
        friction=friction,
        stiffness_scale=stiffness_scale,
        damping_scale=damping_scale,
        marker_arclengths_m=arclengths,
        friction_scale=friction_scale,
    )


def nominal_params(fiber: FiberConfig) -> FiberParams:
    """The configured fiber without randomisation: markers at exactly equal arc length."""
    return _params(fiber, fiber.friction, 1.0, 1.0, np.linspace(0.0, fiber.length_m, fiber.n_markers))


def sample_params(fiber: FiberConfig, rng: np.random.Generator) -> FiberParams:
    """Draw friction, stiffness scale, damping scale and inner-marker jitter uniformly from ``fiber.randomization``.

    Every draw is a scale of the fiber's nominal value: friction = μ × friction_scale (μ the file's ``friction``).

    The end markers stay at the clip and the gripper; inner markers move by at most ``marker_jitter_m`` (and never
    closer than a quarter spacing to a neighbour's nominal place, so their order is kept).
    """
    rnd = fiber.randomization
    fiber.friction_range()  # the drawn μ must stay within [0, 2] (one-line ConfigError)
    friction_scale = float(rng.uniform(rnd.friction_scale.low, rnd.friction_scale.high))
    friction = fiber.friction * friction_scale
    stiffness = float(rng.uniform(rnd.stiffness_scale.low, rnd.stiffness_scale.high))
    damping = float(rng.uniform(rnd.damping_scale.low, rnd.damping_scale.high))
    s = np.linspace(0.0, fiber.length_m, fiber.n_markers)
    jitter = min(rnd.marker_jitter_m, 0.25 * fiber.length_m / (fiber.n_markers - 1))
    if fiber.n_markers > 2:
        s[1:-1] += rng.uniform(-jitter, jitter, size=fiber.n_markers - 2)
    return _params(fiber, friction, stiffness, damping, s, friction_scale)


def resample_polyline(nodes_m: np.ndarray, length_m: float, segments: int) -> np.ndarray:
    """Nodes (S+1, 3) of S equal chords of length L/S that follow the polyline ``nodes_m`` from its first point.

    The polyline's arc length must be within 1 % of ``length_m``; the resampled directions are the polyline's at
    equal arc length, the node positions are rebuilt with exact chord length so the chain starts unstretched (the
    end point moves by the chord shortening of a curved polyline, < 0.1 mm for smooth inputs).
    """
    nodes = np.asarray(nodes_m, dtype=float)
    if nodes.ndim != 2 or nodes.shape[1] != 3 or nodes.shape[0] < 2 or not np.all(np.isfinite(nodes)):
        raise CoilerError(f"fiber initial polyline: expected a finite (K>=2, 3) array of points, got shape {nodes.shape}")
    seg = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    keep = np.concatenate(([True], seg > 1e-12))
    nodes = nodes[keep]
    seg = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    total = float(seg.sum())
    if not abs(total - length_m) <= 0.01 * length_m:
        raise CoilerError(f"fiber initial polyline: arc length {total:.4f} m must be within 1 % of the fiber length {length_m:.4f} m")
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    s = np.linspace(0.0, total, segments + 1)
    pts = np.stack([np.interp(s, cum, nodes[:, k]) for k in range(3)], axis=1)
    d = np.diff(pts, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    out = np.empty((segments + 1, 3))
    out[0] = nodes[0]
    out[1:] = nodes[0] + np.cumsum(d * (length_m / segments), axis=0)
    return out


@dataclass(frozen=True)
class _Attachment:
    constraint_id: int
    body_id: int
    link_index: int
    local_position_m: np.ndarray  # in the body link's URDF frame (unused for the world clamp)


class _WorldClamp:
    """A driven 'gripper' body holding the fiber end for ``attach_end(-1, -1)`` (the world / a kinematic arm).

    A constraint to a world point that is merely moved (`changeConstraint(jointChildPivot=...)`) lags the path: the
    solver sees no velocity, and at 0.1 m/s the end trails ~1.7 mm (4 steps, measured). Instead the clamp is a
    10 kg body (10 kg m^2) without collision, reset every step to where it should be now and given the velocity
    that brings it to the next target at the end of the step, so the constraint solves against the real motion
    (0.03 mm during a drag, 0.06 deg while yawing at 0.5 rad/s). Gravity on it is cancelled each step.
    """

    MASS_KG = 10.0
    INERTIA_KG_M2 = 10.0

    def __init__(self, client: int, position_m: np.ndarray, orientation_xyzw: np.ndarray, dt_s: float) -> None:
        self.client = client
        self.dt_s = dt_s
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=0.005, physicsClientId=client)  # inertia (no NaN), no contact
        self.body_id = p.createMultiBody(
            self.MASS_KG, col, -1, basePosition=list(map(float, position_m)), baseOrientation=list(map(float, orientation_xyzw)), physicsClientId=client
        )
        p.setCollisionFilterGroupMask(self.body_id, -1, 0, 0, physicsClientId=client)
        # without a visual shape TinyRenderer draws the collision sphere (over the end marker): make it transparent
        p.changeVisualShape(self.body_id, -1, rgbaColor=[0.0, 0.0, 0.0, 0.0], physicsClientId=client)
        # heavy and with a large rotational inertia: the fiber's reaction must not turn it within a step (with the
        # sphere's own 1e-5 kg m^2 the end lagged a yawing clamp by 0.7 deg, measured)
        p.changeDynamics(self.body_id, -1, mass=self.MASS_KG, localInertiaDiagonal=[self.INERTIA_KG_M2] * 3, physicsClientId=client)
        p.changeDynamics(self.body_id, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        g = p.getPhysicsEngineParameters(physicsClientId=client)
        self.anti_gravity_n = [-self.MASS_KG * g["gravityAccelerationX"], -self.MASS_KG * g["gravityAccelerationY"], -self.MASS_KG * g["gravityAccelerationZ"]]
        self.pose_p = [float(x) for x in position_m]
        self.pose_q = [float(x) for x in orientation_xyzw]
        self.target_p = self.pose_p
        self.target_q = self.pose_q

    def move(self, position_m, orientation_xyzw) -> None:
        self.target_p = [float(x) for x in position_m]
        self.target_q = [float(x) for x in orientation_xyzw]

    def drive(self) -> None:
        """Before a step: put the body at its pose with the velocity that reaches the target in one step.

        Plain floats (called every physics step): v = (target - pose) / dt; w = rotation vector of
        q_target * conj(q_pose) (world frame) / dt.
        """
        c = self.client
        inv_dt = 1.0 / self.dt_s
        pp, tp = self.pose_p, self.target_p
        v = [(tp[0] - pp[0]) * inv_dt, (tp[1] - pp[1]) * inv_dt, (tp[2] - pp[2]) * inv_dt]
        bx, by, bz, bw = -self.pose_q[0], -self.pose_q[1], -self.pose_q[2], self.pose_q[3]
        ax, ay, az, aw = self.target_q
        rx = aw * bx + ax * bw + ay * bz - az * by
        ry = aw * by - ax * bz + ay * bw + az * bx
        rz = aw * bz + ax * by - ay * bx + az * bw
        rw = aw * bw - ax * bx - ay * by - az * bz
        if rw < 0.0:
            rx, ry, rz, rw = -rx, -ry, -rz, -rw
        sn = math.sqrt(rx * rx + ry * ry + rz * rz)
        k = (2.0 * math.atan2(sn, rw) / sn if sn > 1e-12 else 2.0) * inv_dt
        p.resetBasePositionAndOrientation(self.body_id, pp, self.pose_q, physicsClientId=c)
        p.resetBaseVelocity(self.body_id, v, [rx * k, ry * k, rz * k], physicsClientId=c)
        p.applyExternalForce(self.body_id, -1, self.anti_gravity_n, pp, p.WORLD_FRAME, physicsClientId=c)
        self.pose_p, self.pose_q = tp, self.target_q

    def position_m(self) -> np.ndarray:
        return np.asarray(p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)[0])

    def remove(self) -> None:
        p.removeBody(self.body_id, physicsClientId=self.client)


class FiberChain:
    """One fiber in a PyBullet world: build once, then call `apply_forces()` before every `p.stepSimulation`.

    nodes_m: (S'+1, 3) initial polyline (world frame, m), clip end first; resampled to ``model.segments`` equal
    segments. physics_dt_s: the world's fixed time step (sets the inertia inflation and damping). fixed_start: the
    first node is the clip (position and tangent clamped, tangent = the first segment's initial direction, or
    ``clip_tangent``); otherwise the clip end is free.
    """

    def __init__(
        self,
        client: int,
        fiber: FiberConfig,
        model: FiberModelConfig,
        params: FiberParams,
        nodes_m: np.ndarray,
        physics_dt_s: float,
        fixed_start: bool = True,
        clip_tangent: np.ndarray | None = None,
    ) -> None:
        if not (physics_dt_s > 0.0 and math.isfinite(physics_dt_s)):
            raise CoilerError(f"fiber: physics_dt_s must be > 0, got {physics_dt_s}")
        self.client = client
        self.fiber = fiber
        self.model = model
        self.params = params
        self.segments = S = model.segments
        self.fixed_start = fixed_start
        self.dt_s = physics_dt_s
        L = params.length_m
        self.segment_length_m = L / S
        self._radius_m = 0.5 * params.diameter_m
        nodes = resample_polyline(nodes_m, L, S)
        base_R, seg_R = self._segment_frames(nodes, self.segment_length_m, clip_tangent)
        self._set_joint_gains()
        cols, vis = self._make_shapes()
        self._base_q = Rotation.from_matrix(base_R).as_quat()
        if fixed_start:
            rel_q = self._create_clamped_body(nodes, base_R, seg_R, cols, vis)
        else:
            rel_q = self._create_free_body(nodes, seg_R, cols, vis)
        self._joints = list(range(len(rel_q)))
        self._surface_friction = 1.0
        self._set_link_dynamics()
        self._release_joints(rel_q)
        self._gains = list(zip(self.k_bend.tolist(), self.k_twist.tolist(), self.c_bend.tolist(), self.c_twist.tolist()))
        self._beads = self._make_beads()
        self._attachment: _Attachment | None = None
        self._clamp: _WorldClamp | None = None
        self._start_clamp: _WorldClamp | None = None  # `attach_start_world`: the start end held by a second gripper
        self._start_constraint = -1
        self._zero_torques = [[0.0, 0.0, 0.0]] * len(self._joints)

    # ------------------------------------------------------------------------------------------------ construction
    @staticmethod
    def _segment_frames(nodes: np.ndarray, l: float, clip_tangent: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Base frame (3, 3) and segment frames (S, 3, 3), z along each segment: parallel transported, zero twist.

        The base frame's z is ``clip_tangent`` if given, else the first segment's direction.
        """
        d = np.diff(nodes, axis=0) / l
        if clip_tangent is not None:
            t0 = np.asarray(clip_tangent, dtype=float)
            base_R = frame_with_z(t0)
        else:
            base_R = frame_with_z(d[0])
        seg_R = np.empty((len(d), 3, 3))
        prev_R = base_R
        for j in range(len(d)):
            turn = min_rotation(prev_R[:, 2], d[j])
            if turn is None:
                raise CoilerError("initial fiber polyline folds back on itself (180 degree kink between two segments)")
            seg_R[j] = turn @ prev_R
            prev_R = seg_R[j]
        return base_R, seg_R

    def _set_joint_gains(self) -> None:
        """Joint stiffness, (inflated) segment inertia and damping: ``k_*``, ``inertia_*``, ``c_*``, ``segment_mass_kg``."""
        params, model, l, r, S = self.params, self.model, self.segment_length_m, self._radius_m, self.segments
        self.k_bend, self.k_twist = self._joint_stiffness(params, l, S, self.fixed_start)
        mass = params.mass_per_length_kg_m * l
        i_perp = mass * (l * l / 12.0 + r * r / 4.0)
        i_axial = 0.5 * mass * r * r
        # inflate to sqrt(k/I) * dt = joint_omega_dt with k the inner-joint stiffness (the clip joint's 2k gives the
        # first segment a sqrt(1.5) higher local frequency: inside the margin of explicit integration). Explicit
        # damping is stable only while c dt / I = 2 zeta sqrt(k/I) dt stays small (zeta = 3 blew up at 0.125,
        # measured), so for zeta > 1 the inertia is inflated further, keeping c dt / I <= 2 joint_omega_dt.
        zeta = params.damping_ratio * model.joint_damping_gain
        w_target = model.joint_omega_dt / max(1.0, zeta) / self.dt_s  # rad/s
        k_ref_b = params.bending_stiffness_nm2 / l
        k_ref_t = min(params.torsional_stiffness_nm2, params.bending_stiffness_nm2) / l
        self.inertia_bend = max(i_perp, k_ref_b / w_target**2)
        self.inertia_twist = max(i_axial, k_ref_t / w_target**2)
        self.c_bend = zeta * 2.0 * np.sqrt(self.k_bend * self.inertia_bend)
        self.c_twist = zeta * 2.0 * np.sqrt(self.k_twist * self.inertia_twist)
        self.segment_mass_kg = mass

    def _make_shapes(self) -> tuple[list[int], list[int]]:
        """Per segment its collision shape (every ``contact_every``-th segment and the last; -1 = none) and visual
        shape; also places the markers on the segments."""
        model, l, r, S, client = self.model, self.segment_length_m, self._radius_m, self.segments, self.client
        if model.collision == "sphere":
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=r, collisionFramePosition=[0, 0, l / 2], physicsClientId=client)
        else:
            col = p.createCollisionShape(p.GEOM_CAPSULE, radius=r, height=l, collisionFramePosition=[0, 0, l / 2], physicsClientId=client)
        n_c = model.contact_every
        cols = [col if (j % n_c == 0 or j == S - 1) else -1 for j in range(S)]
        vis_r = model.fiber_visual_radius_m or r
        self._marker_seg, self._marker_off = self._marker_placement(self.params.marker_arclengths_m, l, S)
        vis = [self._segment_visual(l, vis_r)] * S
        return cols, vis

    def _self_collision_flags(self) -> int:
        """Self-collision of non-adjacent segments. EXCLUDE_PARENT, not EXCLUDE_ALL_PARENTS: in a chain every earlier
        segment is an ancestor, so the latter turns all self-contact off (pybullet 3.2.7: a loop pulled tight passed
        through itself with it, measured in tests/test_fiber_self_contact.py)."""
        return p.URDF_USE_SELF_COLLISION | p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT if self.model.self_collision else 0

    def _create_clamped_body(self, nodes: np.ndarray, base_R: np.ndarray, seg_R: np.ndarray, cols: list[int],
                             vis: list[int]) -> list[np.ndarray]:
        """The chain on a massless fixed base at the clip (every segment a link); returns the initial joint rotations."""
        S, l, mass = self.segments, self.segment_length_m, self.segment_mass_kg
        self.body_id = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=-1,
            basePosition=nodes[0].tolist(),
            baseOrientation=self._base_q.tolist(),
            linkMasses=[mass] * S,
            linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=vis,
            linkPositions=[[0.0, 0.0, 0.0]] + [[0.0, 0.0, l]] * (S - 1),
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * S,
            linkInertialFramePositions=[[0.0, 0.0, l / 2]] * S,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * S,
            linkParentIndices=list(range(S)),
            linkJointTypes=[p.JOINT_SPHERICAL] * S,
            linkJointAxis=[[0.0, 0.0, 1.0]] * S,
            flags=self._self_collision_flags(),
            physicsClientId=self.client,
        )
        self._links = list(range(S))  # bullet link index of segment j (-1 = base)
        parents = [base_R] + [seg_R[j] for j in range(S - 1)]
        return [Rotation.from_matrix(parents[j].T @ seg_R[j]).as_quat() for j in range(S)]

    def _create_free_body(self, nodes: np.ndarray, seg_R: np.ndarray, cols: list[int], vis: list[int]) -> list[np.ndarray]:
        """The chain with segment 0 as a free base (no clip); returns the initial joint rotations."""
        S, l, mass = self.segments, self.segment_length_m, self.segment_mass_kg
        self.body_id = p.createMultiBody(
            baseMass=mass,
            baseCollisionShapeIndex=cols[0],
            baseVisualShapeIndex=vis[0],
            basePosition=nodes[0].tolist(),
            baseOrientation=Rotation.from_matrix(seg_R[0]).as_quat().tolist(),
            baseInertialFramePosition=[0.0, 0.0, l / 2],
            linkMasses=[mass] * (S - 1),
            linkCollisionShapeIndices=cols[1:],
            linkVisualShapeIndices=vis[1:],
            linkPositions=[[0.0, 0.0, l]] * (S - 1),
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * (S - 1),
            linkInertialFramePositions=[[0.0, 0.0, l / 2]] * (S - 1),
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * (S - 1),
            linkParentIndices=list(range(S - 1)),
            linkJointTypes=[p.JOINT_SPHERICAL] * (S - 1),
            linkJointAxis=[[0.0, 0.0, 1.0]] * (S - 1),
            flags=self._self_collision_flags(),
            physicsClientId=self.client,
        )
        self._links = [-1] + list(range(S - 1))  # bullet link index of segment j (-1 = base)
        return [Rotation.from_matrix(seg_R[j - 1].T @ seg_R[j]).as_quat() for j in range(1, S)]

    def _set_link_dynamics(self) -> None:
        """Mass and inertia first, damping and friction in a separate call (Bullet ignores one if both are given)."""
        body, client, model = self.body_id, self.client, self.model
        for li in self._links:
            p.changeDynamics(body, li, mass=self.segment_mass_kg,
                             localInertiaDiagonal=[self.inertia_bend, self.inertia_bend, self.inertia_twist], physicsClientId=client)
        for li in self._links:
            p.changeDynamics(
                body,
                li,
                lateralFriction=self.params.friction / self._surface_friction,
                spinningFriction=0.0,
                rollingFriction=0.0,
                restitution=0.0,
                linearDamping=model.linear_damping,
                angularDamping=model.angular_damping,
                frictionAnchor=1 if model.friction_anchor else 0,
                physicsClientId=client,
            )

    def _release_joints(self, rel_q: list[np.ndarray]) -> None:
        """Disable the default joint motors (targetPosition must be given, else the zero force is not applied) and set
        the initial joint rotations ``rel_q`` (quaternions xyzw)."""
        n_j = len(self._joints)
        if not n_j:
            return
        body, client = self.body_id, self.client
        p.setJointMotorControlMultiDofArray(
            body, self._joints, p.POSITION_CONTROL, targetPositions=[[0.0, 0.0, 0.0, 1.0]] * n_j, forces=[[0.0, 0.0, 0.0]] * n_j, physicsClientId=client
        )
        for ji, q in zip(self._joints, rel_q):
            p.resetJointStateMultiDof(body, ji, q.tolist(), [0.0, 0.0, 0.0], physicsClientId=client)

    @staticmethod
    def _joint_stiffness(params: FiberParams, l: float, S: int, fixed_start: bool) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint bending and twist stiffness (N m / rad), joint 0 first.

        Each inner joint lumps the bending of the length l around it: k = EI/l. The clip joint lumps only the half
        segment [0, l/2] on the fiber side of the clamp, k = 2 EI / l. For a tip load P (small deflection, moment
        M(s) = P (L - s)) the uniform choice gives a tip deflection P l^3/EI * sum_{j=1..S} j^2 = PL^3/3EI (1 + 3/(2S)
        + ...), the half-segment clip joint P l^3/EI (sum j^2 - S^2/2) = PL^3/3EI (1 + 1/(2 S^2)).
        """
        ei, gj = params.bending_stiffness_nm2, params.torsional_stiffness_nm2
        n = S if fixed_start else S - 1
        kb = np.full(n, ei / l)
        kt = np.full(n, min(gj, ei) / l)
        if fixed_start:
            kb[0] *= 2.0
            kt[0] *= 2.0
        return kb, kt

    @staticmethod
    def _marker_placement(s: np.ndarray, l: float, S: int) -> tuple[np.ndarray, np.ndarray]:
        seg = np.clip(np.floor(s / l + 1e-9).astype(int), 0, S - 1)
        return seg, s - seg * l

    def _segment_visual(self, l: float, r: float) -> int:
        """Visual shape of one segment: a capsule in the fiber colour (beads are separate bodies, see `sync_visuals`)."""
        return p.createVisualShape(
            p.GEOM_CAPSULE, radius=r, length=l, visualFramePosition=[0, 0, l / 2], rgbaColor=list(self.model.fiber_rgba), physicsClientId=self.client
        )

    def _make_beads(self) -> list[int]:
        """One visual-only static body per marker (no collision, no mass).

        PyBullet colours a link's visual shapes all alike (changeVisualShape ignores shapeIndex in 3.2.7, measured),
        so beads cannot share a link with the fiber capsule; separate bodies moved by `sync_visuals` keep the
        physics chain untouched and cost 13 pose resets per rendered frame.
        """
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=0.5 * self.fiber.marker_diameter_m, rgbaColor=list(self.model.marker_rgba), physicsClientId=self.client)
        beads = []
        for pos in self.marker_positions_m():
            beads.append(p.createMultiBody(0.0, -1, vis, basePosition=pos.tolist(), physicsClientId=self.client))
        return beads

    def sync_visuals(self) -> None:
        """Move the marker beads onto the fiber. Call before rendering (not needed for physics)."""
        for b, pos in zip(self._beads, self.marker_positions_m()):
            p.resetBasePositionAndOrientation(b, pos.tolist(), [0.0, 0.0, 0.0, 1.0], physicsClientId=self.client)

    def set_visible(self, visible: bool) -> None:
        """Draw the fiber and its beads, or not (alpha 0: TinyRenderer skips them); visual only, physics untouched."""
        fiber = list(self.model.fiber_rgba) if visible else [0.0, 0.0, 0.0, 0.0]
        for link in range(-1, p.getNumJoints(self.body_id, physicsClientId=self.client)):
            p.changeVisualShape(self.body_id, link, rgbaColor=fiber, physicsClientId=self.client)
        self.set_marker_rgba(self.model.marker_rgba if visible else (0.0, 0.0, 0.0, 0.0))

    def set_marker_rgba(self, rgba: Rgba) -> None:
        """Recolour the marker beads (RGBA, 0..1)."""
        for b in self._beads:
            p.changeVisualShape(b, -1, rgbaColor=list(rgba), physicsClientId=self.client)

    # ------------------------------------------------------------------------------------------------ state
    def _states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per segment: frame origin (S, 3) world, orientation (S, 4) xyzw, angular velocity (S, 3) world."""
        c = self.client
        links = [li for li in self._links if li >= 0]
        st = p.getLinkStates(self.body_id, links, computeLinkVelocity=1, computeForwardKinematics=1, physicsClientId=c)
        pos = [s[4] for s in st]
        orn = [s[5] for s in st]
        ang = [s[7] for s in st]
        if not self.fixed_start:
            bp, bq = p.getBasePositionAndOrientation(self.body_id, physicsClientId=c)
            _, bw = p.getBaseVelocity(self.body_id, physicsClientId=c)
            # base position is its centre of mass: move back to the segment start
            R0 = quat_matrix(np.asarray(bq))
            pos.insert(0, tuple(np.asarray(bp) - R0[:, 2] * (self.segment_length_m / 2)))
            orn.insert(0, bq)
            ang.insert(0, bw)
        return np.asarray(pos, dtype=float), np.asarray(orn, dtype=float), np.asarray(ang, dtype=float)

    def joint_torques(self) -> np.ndarray:
        """The elastic + damping torques (n_joints, 3) in each joint's child frame, from the current state.

        Joint rotation and relative angular velocity come straight from `getJointStatesMultiDof` (the quaternion of
        the child in the parent frame, the angular velocity in the child frame: checked equal to the computation from
        link states); that call returns empty tuples from joint index 31 up (pybullet 3.2.7, measured), hence segments <= 31.
        """
        return np.asarray(self._torque_list(), dtype=float).reshape(-1, 3)

    def _torque_list(self) -> list[list[float]]:
        """`joint_torques` in plain floats (measured 54 us vs 93 us with numpy for 24 joints: numpy's per-call
        overhead dominates on such small arrays). Rotation vector = v * 2 atan2(|v|, |w|) / |v| * sign(w) of the
        joint quaternion (v, w), i.e. the shorter rotation; its z part is the twist about the child's axis."""
        js = p.getJointStatesMultiDof(self.body_id, self._joints, physicsClientId=self.client)
        out = []
        acc = 0.0
        for (q, w, _, _), (kb, kt, cb, ct) in zip(js, self._gains):
            x, y, z, qw = q
            sn = math.sqrt(x * x + y * y + z * z)
            if sn > 1e-12:
                sc = math.atan2(sn, abs(qw)) * (2.0 if qw >= 0.0 else -2.0) / sn
            else:
                sc = 2.0 if qw >= 0.0 else -2.0
            t = [-(kb * x * sc + cb * w[0]), -(kb * y * sc + cb * w[1]), -(kt * z * sc + ct * w[2])]
            acc += t[0] + t[1] + t[2]
            out.append(t)
        if not math.isfinite(acc):  # a numerical fault: never raise in the hot path, the state shows it
            out = [[v if math.isfinite(v) else 0.0 for v in t] for t in out]
        return out

    def apply_forces(self) -> None:
        """Compute and set the joint torques for the next `p.stepSimulation` (Bullet clears them after each step).

        Never raises on a numerical fault: non-finite torques are replaced by zero (the fault shows in the state).
        """
        if self._clamp is not None:
            self._clamp.drive()
        if self._start_clamp is not None:
            self._start_clamp.drive()
        if not self._joints:
            return
        p.setJointMotorControlMultiDofArray(
            self.body_id, self._joints, p.TORQUE_CONTROL, forces=self._torque_list(), physicsClientId=self.client
        )

    def node_positions_m(self) -> np.ndarray:
        """(S+1, 3) world positions of the segment ends, clip end first."""
        pos, q, _ = self._states()
        R = quat_matrix(q)
        end = pos[-1] + R[-1][:, 2] * self.segment_length_m
        return np.vstack((pos, end[None, :]))

    def segment_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(S, 3) segment start positions and (S, 3, 3) rotation matrices (columns = segment x, y, z=tangent), world."""
        pos, q, _ = self._states()
        return pos, quat_matrix(q)

    def marker_positions_m(self) -> np.ndarray:
        """(n_markers, 3) world positions of the markers (centre line at ``params.marker_arclengths_m``)."""
        pos, q, _ = self._states()
        R = quat_matrix(q)
        seg = self._marker_seg
        return pos[seg] + R[seg][:, :, 2] * self._marker_off[:, None]

    def segment_velocities_m_s(self) -> np.ndarray:
        """(S, 3) world linear velocities of the segments' centres of mass."""
        links = [li for li in self._links if li >= 0]
        st = p.getLinkStates(self.body_id, links, computeLinkVelocity=1, physicsClientId=self.client)
        v = [s[6] for s in st]
        if not self.fixed_start:
            v.insert(0, p.getBaseVelocity(self.body_id, physicsClientId=self.client)[0])
        return np.asarray(v, dtype=float)

    def end_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and orientation (4,) xyzw of the free-end frame (+z = fiber tangent out of the fiber)."""
        pos, q, _ = self._states()
        R = quat_matrix(q[-1])
        return pos[-1] + R[:, 2] * self.segment_length_m, q[-1].copy()

    def max_joint_gap_m(self) -> float:
        """Largest separation between neighbouring segment ends, and between the fiber end and its clamp point (m).

        Inside the chain the joints are exact (reduced coordinates); this mostly measures the gripper clamp's error
        and catches numerical blow-up (returns inf on non-finite state).
        """
        pos, q, _ = self._states()
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
            return math.inf
        R = quat_matrix(q)
        ends = pos + R[:, :, 2] * self.segment_length_m
        gaps = np.linalg.norm(ends[:-1] - pos[1:], axis=1)
        gap = float(gaps.max()) if gaps.size else 0.0
        if self._attachment is not None:
            gap = max(gap, self.attachment_error_m())
        if self._start_clamp is not None:
            gap = max(gap, self.start_attachment_error_m())
        return gap

    def attachment_error_m(self) -> float:
        """Distance between the fiber's end and the point it is clamped to (m); 0 when not attached."""
        a = self._attachment
        if a is None:
            return 0.0
        end, _ = self.end_pose_world()
        if self._clamp is not None:
            target = self._clamp.position_m()
        else:
            ls = p.getLinkState(a.body_id, a.link_index, computeForwardKinematics=1, physicsClientId=self.client) if a.link_index >= 0 else None
            if ls is not None:
                fp, fq = ls[4], ls[5]
            else:
                fp, fq = p.getBasePositionAndOrientation(a.body_id, physicsClientId=self.client)
                # base pose is the inertial frame: convert to the URDF base frame
                info = p.getDynamicsInfo(a.body_id, -1, physicsClientId=self.client)
                fp, fq = p.multiplyTransforms(fp, fq, *p.invertTransform(info[3], info[4]))
            target = np.asarray(fp) + quat_matrix(np.asarray(fq)) @ a.local_position_m
        return float(np.linalg.norm(end - target))

    # ------------------------------------------------------------------------------------------------ clamps, contact
    def attach_end(
        self,
        body_id: int,
        link_index: int,
        local_position_m=None,
        local_orientation_xyzw=None,
    ) -> None:
        """Clamp the free end (position + orientation) to a link of another body (body_id=-1: the world).

        local_position_m / local_orientation_xyzw: the fiber-end frame (+z = tangent out of the fiber) in the link's
        URDF frame (as `getLinkState(...)[4:6]`; world frame for body_id=-1). None = where the end is now (the end
        should already be there: a mismatch is pulled in by the constraint and jerks the fiber).

        body_id=-1 creates a driven clamp body (see `_WorldClamp`) that `move_world_clamp` steers: use it for an arm
        that is moved kinematically (joint states reset every step). A constraint to a link of a dynamic arm needs
        nothing more. The clamp force is limited to ``clamp_max_force_n``: pulling the fiber taut cannot stretch it,
        the end then trails the clamp instead (see `attachment_error_m`: a taut-fiber indicator).
        """
        if self._attachment is not None:
            raise CoilerError("fiber: the free end is already attached (call detach_end first)")
        c = self.client
        end_p, end_q = self.end_pose_world()
        if body_id < 0:
            link_p, link_q = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
            com_p, com_q = link_p, link_q
        else:
            if link_index >= 0:
                ls = p.getLinkState(body_id, link_index, computeForwardKinematics=1, physicsClientId=c)
                link_p, link_q = np.asarray(ls[4]), np.asarray(ls[5])
            else:
                bp, bq = p.getBasePositionAndOrientation(body_id, physicsClientId=c)
                info0 = p.getDynamicsInfo(body_id, -1, physicsClientId=c)
                fp, fq = p.multiplyTransforms(bp, bq, *p.invertTransform(info0[3], info0[4]))
                link_p, link_q = np.asarray(fp), np.asarray(fq)
            info = p.getDynamicsInfo(body_id, link_index, physicsClientId=c)
            com_p, com_q = np.asarray(info[3]), np.asarray(info[4])  # inertial frame in the link frame
        if local_position_m is None or local_orientation_xyzw is None:
            inv_p, inv_q = p.invertTransform(link_p.tolist(), link_q.tolist())
            lp, lq = p.multiplyTransforms(inv_p, inv_q, end_p.tolist(), end_q.tolist())
            local_position_m = lp if local_position_m is None else local_position_m
            local_orientation_xyzw = lq if local_orientation_xyzw is None else local_orientation_xyzw
        lp = np.asarray(local_position_m, dtype=float)
        lq = np.asarray(local_orientation_xyzw, dtype=float)
        if body_id < 0:
            self._clamp = _WorldClamp(c, lp, lq, self.dt_s)
            body_id, link_index = self._clamp.body_id, -1
            child_p, child_q = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
        elif body_id >= 0:
            # constraint frames are relative to the centre of mass, not the joint frame (a wrong offset silently stretched
            # the fiber by 15 mm in an early trial)
            inv_p, inv_q = p.invertTransform(com_p.tolist(), com_q.tolist())
            child_p, child_q = p.multiplyTransforms(inv_p, inv_q, lp.tolist(), lq.tolist())
        last = self._links[-1]
        cid = p.createConstraint(
            self.body_id,
            last,
            body_id,
            link_index,
            p.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            parentFramePosition=[0.0, 0.0, self.segment_length_m / 2],
            childFramePosition=list(child_p),
            parentFrameOrientation=[0.0, 0.0, 0.0, 1.0],
            childFrameOrientation=list(child_q),
            physicsClientId=c,
        )
        p.changeConstraint(cid, maxForce=self.model.clamp_max_force_n, erp=self.model.clamp_erp, physicsClientId=c)
        self._attachment = _Attachment(cid, body_id, link_index, lp)

    def move_world_clamp(self, position_m, orientation_xyzw) -> None:
        """Set where the world clamp (``attach_end(-1, -1)``) is at the END of the next physics step (world frame).

        Call before `apply_forces` (which drives the clamp body); the clamp's velocity over the step is the
        difference to the previous target over dt. Without a call the clamp stays where it is.
        """
        if self._clamp is None:
            raise CoilerError("fiber: move_world_clamp needs the end attached to the world (attach_end(-1, -1, ...))")
        self._clamp.move(position_m, orientation_xyzw)

    def detach_end(self) -> None:
        """Release the end clamp (no-op when not attached)."""
        if self._attachment is not None:
            p.removeConstraint(self._attachment.constraint_id, physicsClientId=self.client)
            self._attachment = None
        if self._clamp is not None:
            self._clamp.remove()
            self._clamp = None

    # -- the start end held by a second (kinematic) gripper: two-arm cells, no clip ------------------------------------
    def start_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and orientation (4,) xyzw of the start-end frame (the first node; +z = tangent into the fiber)."""
        pos, q, _ = self._states()
        return pos[0].copy(), q[0].copy()

    def attach_start_world(self) -> None:
        """Clamp the start end (position + orientation, where it is now) to a driven world clamp (`_WorldClamp`).

        Only for a chain built with ``fixed_start=False`` (with a clip the start is the fixed base already). Steer it
        with `move_start_clamp`; force-limited like the end clamp (``clamp_max_force_n``): a fiber pulled beyond its
        length trails the clamp, i.e. slips (`start_attachment_error_m`).
        """
        if self.fixed_start:
            raise CoilerError("fiber: attach_start_world needs a chain without a clip (fixed_start=False)")
        if self._start_clamp is not None:
            raise CoilerError("fiber: the start end is already attached")
        c = self.client
        start_p, start_q = self.start_pose_world()
        self._start_clamp = _WorldClamp(c, start_p, start_q, self.dt_s)
        # the base's constraint frame is relative to its centre of mass, at l/2 along the segment
        cid = p.createConstraint(
            self.body_id, -1, self._start_clamp.body_id, -1, p.JOINT_FIXED, [0.0, 0.0, 0.0],
            parentFramePosition=[0.0, 0.0, -self.segment_length_m / 2], childFramePosition=[0.0, 0.0, 0.0],
            parentFrameOrientation=[0.0, 0.0, 0.0, 1.0], childFrameOrientation=[0.0, 0.0, 0.0, 1.0], physicsClientId=c,
        )
        p.changeConstraint(cid, maxForce=self.model.clamp_max_force_n, erp=self.model.clamp_erp, physicsClientId=c)
        self._start_constraint = cid

    def move_start_clamp(self, position_m, orientation_xyzw) -> None:
        """Where the start clamp is at the END of the next physics step (world frame); see `move_world_clamp`."""
        if self._start_clamp is None:
            raise CoilerError("fiber: move_start_clamp needs attach_start_world() first")
        self._start_clamp.move(position_m, orientation_xyzw)

    def start_attachment_error_m(self) -> float:
        """Distance between the fiber's start and its clamp point (m); 0 when not attached."""
        if self._start_clamp is None:
            return 0.0
        start, _ = self.start_pose_world()
        return float(np.linalg.norm(start - self._start_clamp.position_m()))

    def match_surface_friction(self, surface_body_id: int, surface_link_index: int = -1) -> None:
        """Set the fiber's Bullet friction so that (fiber x surface) = params.friction for that surface.

        Bullet multiplies the two coefficients; by default the fiber assumes a surface coefficient of 1.0.
        """
        mu_s = float(p.getDynamicsInfo(surface_body_id, surface_link_index, physicsClientId=self.client)[1])
        if not mu_s > 0.0:
            raise CoilerError(f"fiber: surface body {surface_body_id} has lateral friction {mu_s}; expected > 0")
        self._surface_friction = mu_s
        for li in self._links:
            p.changeDynamics(self.body_id, li, lateralFriction=self.params.friction / mu_s, physicsClientId=self.client)

    def remove(self) -> None:
        """Remove the fiber (and its clamp) from the world."""
        self.detach_end()
        if self._start_clamp is not None:
            p.removeConstraint(self._start_constraint, physicsClientId=self.client)
            self._start_clamp.remove()
            self._start_clamp = None
        for b in self._beads:
            p.removeBody(b, physicsClientId=self.client)
        self._beads = []
        p.removeBody(self.body_id, physicsClientId=self.client)
