"""Physics validation scenes for the fiber model: each builds its own headless PyBullet world and reports what it measured.

Used by `coiler validate ...` (for people) and by tests/test_fiber_physics.py (against independent references).

- `cantilever`: clamp at the origin, rod along +x, no gravity, no table; a tip force of constant direction -y,
  P = alpha EI / L^2, ramped in and held until the rod is at rest (large-deflection elastica regime).
- `sag`: the same clamp with gravity and no table: the rod sags under its own weight.
- `drag`: the fiber on a table, the clip at the origin, the free end held by the chain's driven world clamp that
  drags it, then pushes it back (compression), then stops; reports joint gaps, lift-off and creep after stopping.
- `slide`: one fiber segment on the table pushed by a horizontal force: sticks below mu m g, slides above with the
  Coulomb deceleration.

Settling: the statics do not depend on damping, so `cantilever` and `sag` add Bullet's absolute angular damping
(`settle_damping_1_s`) to kill the slow, lightly damped global bending modes of the inertia-inflated chain, and stop
when the fastest node moves slower than `settle_speed_m_s` for `settle_hold_s`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import pybullet as p

from coiler.core.constants import G_M_S2
from coiler.core.errors import CoilerError
from coiler.core.schemas import FiberConfig
from sim_rig.fiber import FiberChain, FiberModelConfig, FiberParams, nominal_params


def _world(dt_s: float, gravity: bool) -> int:
    client = p.connect(p.DIRECT)
    p.setTimeStep(dt_s, physicsClientId=client)
    p.setGravity(0.0, 0.0, -G_M_S2 if gravity else 0.0, physicsClientId=client)
    p.setPhysicsEngineParameter(numSolverIterations=10, physicsClientId=client)
    return client


def _straight_nodes(length_m: float, segments: int, z_m: float = 0.0) -> np.ndarray:
    n = segments + 1
    return np.stack([np.linspace(0.0, length_m, n), np.zeros(n), np.full(n, z_m)], axis=1)


def _check_length(fiber: FiberConfig) -> None:
    if not (fiber.length_m > 0.0 and math.isfinite(fiber.length_m)):
        raise CoilerError(f"fiber '{fiber.name}': length_m must be > 0, got {fiber.length_m}")


@dataclass(frozen=True)
class StaticResult:
    """Settled tip of a clamped rod (clamp at the origin, rod initially along +x): metres, seconds."""

    tip_x_m: float
    tip_y_m: float
    tip_z_m: float
    settled: bool
    settle_time_s: float
    steps: int
    final_max_speed_m_s: float
    wall_time_s: float
    ms_per_step: float

    def as_dict(self) -> dict:
        return asdict(self)


def _settle(
    client: int,
    chain: FiberChain,
    dt_s: float,
    load,  # callable(t_s) -> None, applies external loads for this step
    ramp_s: float,
    max_time_s: float,
    speed_m_s: float,
    hold_s: float,
) -> StaticResult:
    steps_max = int(round(max_time_s / dt_s))
    hold_steps = max(1, int(round(hold_s / dt_s)))
    check_every = 8
    quiet = 0
    prev = chain.node_positions_m()
    t_wall = time.perf_counter()
    settled = False
    speed = math.inf
    k = 0
    for k in range(1, steps_max + 1):
        chain.apply_forces()
        load(k * dt_s)
        p.stepSimulation(physicsClientId=client)
        if k % check_every == 0:
            nodes = chain.node_positions_m()
            if not np.all(np.isfinite(nodes)):
                break
            speed = float(np.max(np.linalg.norm(nodes - prev, axis=1))) / (check_every * dt_s)
            prev = nodes
            if k * dt_s > ramp_s and speed < speed_m_s:
                quiet += check_every
                if quiet >= hold_steps:
                    settled = True
                    break
            else:
                quiet = 0
    wall = time.perf_counter() - t_wall
    tip = chain.node_positions_m()[-1]
    return StaticResult(
        tip_x_m=float(tip[0]),
        tip_y_m=float(tip[1]),
        tip_z_m=float(tip[2]),
        settled=settled,
        settle_time_s=k * dt_s,
        steps=k,
        final_max_speed_m_s=speed,
        wall_time_s=wall,
        ms_per_step=1e3 * wall / max(k, 1),
    )


def cantilever(
    fiber: FiberConfig,
    model: FiberModelConfig,
    alpha: float,
    params: FiberParams | None = None,
    settle_damping_1_s: float = 3.0,
    ramp_s: float = 1.0,
    max_time_s: float = 30.0,
    settle_speed_m_s: float = 5e-5,
    settle_hold_s: float = 0.3,
) -> StaticResult:
    """Tip of the horizontally clamped rod under a constant-direction tip force P = alpha EI/L^2 along -y.

    No gravity, no table. The force is ramped in linearly over ``ramp_s`` (a sudden load throws the light,
    inertia-inflated chain around) and applied at the rod's end point in the world frame.
    """
    _check_length(fiber)
    if not (math.isfinite(alpha) and alpha >= 0.0):
        raise CoilerError(f"cantilever: alpha must be a finite number >= 0, got {alpha}")
    params = params or nominal_params(fiber)
    dt = 1.0 / model.physics_hz
    client = _world(dt, gravity=False)
    try:
        m = model.model_copy(update={"angular_damping": model.angular_damping + settle_damping_1_s})
        chain = FiberChain(client, fiber, m, params, _straight_nodes(params.length_m, model.segments), dt)
        force = alpha * params.bending_stiffness_nm2 / params.length_m**2
        last = chain.segments - 1

        def load(t: float) -> None:
            scale = min(1.0, t / ramp_s) if ramp_s > 0 else 1.0
            end, _ = chain.end_pose_world()
            p.applyExternalForce(chain.body_id, last, [0.0, -force * scale, 0.0], end.tolist(), p.WORLD_FRAME, physicsClientId=client)

        return _settle(client, chain, dt, load, ramp_s, max_time_s, settle_speed_m_s, settle_hold_s)
    finally:
        p.disconnect(client)


def sag(
    fiber: FiberConfig,
    model: FiberModelConfig,
    params: FiberParams | None = None,
    settle_damping_1_s: float = 3.0,
    max_time_s: float = 30.0,
    settle_speed_m_s: float = 5e-5,
    settle_hold_s: float = 0.3,
) -> StaticResult:
    """Tip of the horizontally clamped rod sagging under its own weight (gravity -z; no table).

    The reported tip_y_m is the vertical coordinate (z) so that the result reads like the planar elastica
    (rod along +x, load along -y).
    """
    _check_length(fiber)
    params = params or nominal_params(fiber)
    dt = 1.0 / model.physics_hz
    client = _world(dt, gravity=True)
    try:
        m = model.model_copy(update={"angular_damping": model.angular_damping + settle_damping_1_s})
        chain = FiberChain(client, fiber, m, params, _straight_nodes(params.length_m, model.segments), dt)
        res = _settle(client, chain, dt, lambda t: None, 0.5, max_time_s, settle_speed_m_s, settle_hold_s)
        return StaticResult(**{**res.as_dict(), "tip_y_m": res.tip_z_m, "tip_z_m": res.tip_y_m})
    finally:
        p.disconnect(client)


def elastica_tip_load(alpha: float) -> tuple[float, float]:
    """Reference tip (x/L, y/L) of the tip-loaded cantilever elastica (closed form, Bisshopp & Drucker 1945).

    For the command's printout only; the tests check against their own, independent solutions (tests/elastica.py).
    With phi0 the tip angle, k^2 = (1 + sin phi0)/2, sin phi1 = 1/(sqrt(2) k): sqrt(alpha) = K(k) - F(phi1, k),
    x/L = sqrt(2 sin phi0 / alpha), y/L = -(1 - 2/sqrt(alpha) (E(k) - E(phi1, k))).
    """
    from scipy.optimize import brentq
    from scipy.special import ellipeinc, ellipkinc

    if alpha <= 0.0:
        return 1.0, 0.0

    def parts(phi0: float) -> tuple[float, float, float]:
        m = 0.5 * (1.0 + math.sin(phi0))
        phi1 = math.asin(min(1.0, 1.0 / math.sqrt(2.0 * m)))
        return m, phi1, ellipkinc(math.pi / 2, m) - ellipkinc(phi1, m) - math.sqrt(alpha)

    phi0 = brentq(lambda ph: parts(ph)[2], 1e-12, math.pi / 2 - 1e-12, xtol=1e-15, maxiter=200)
    m, phi1, _ = parts(phi0)
    x = math.sqrt(2.0 * math.sin(phi0) / alpha)
    y = -(1.0 - 2.0 / math.sqrt(alpha) * (ellipeinc(math.pi / 2, m) - ellipeinc(phi1, m)))
    return x, float(y)


# ------------------------------------------------------------------------------------------------------------ table
def _table(client: int) -> int:
    """An infinite table plane at z = 0 with lateral friction 1 (the fiber's coefficient is then the effective one)."""
    plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    body = p.createMultiBody(0.0, plane, physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=1.0, restitution=0.0, physicsClientId=client)
    return body


def arc_nodes(length_m: float, chord_m: float, n: int, z_m: float) -> np.ndarray:
    """(n, 3) points of a circular arc of arc length ``length_m`` from the origin to (chord_m, 0, z), bulging to -y."""
    from scipy.optimize import brentq

    if not 0.0 < chord_m < length_m:
        raise CoilerError(f"arc: chord {chord_m} must be in (0, length {length_m})")
    if chord_m >= length_m * 2.0 / math.pi:  # less than a half circle
        radius = brentq(lambda r: 2.0 * r * math.asin(min(1.0, chord_m / (2.0 * r))) - length_m, chord_m / 2.0, 1e6)
        half = math.asin(chord_m / (2.0 * radius))
    else:
        raise CoilerError(f"arc: chord {chord_m} too short for a single arc of length {length_m}")
    a = np.linspace(-half, half, n)
    return np.stack([radius * np.sin(a) + chord_m / 2.0, -(radius * np.cos(a) - radius * math.cos(half)), np.full(n, z_m)], axis=1)


@dataclass(frozen=True)
class DragResult:
    """Held end dragged sideways, then pushed towards the clip (compression), then stopped, on a table. SI units."""

    drag_m: float
    compress_m: float
    speed_m_s: float
    accel_m_s2: float
    finite: bool
    max_joint_gap_m: float  # between neighbouring segments and between the fiber end and the clamp
    max_clamp_error_m: float  # between the fiber end and the clamp only
    max_lift_m: float  # highest centre line above its resting height (radius) on the table
    min_height_m: float  # lowest centre line height (penetration shows as < radius)
    creep_m_s: float  # fastest node speed averaged over [rest_delay_s, rest_delay_s + rest_window_s] after stopping
    creep_final_m_s: float  # the same over the last rest_window_s of the rest phase
    rest_s: float
    steps: int
    ms_per_step: float  # wall time per physics step including the measurements of this scene
    snapshot_times_s: tuple = ()  # times (s from the start of the motion) of marker_snapshots_m
    marker_snapshots_m: tuple = ()  # (n_markers, 3) marker positions at those times (world, m)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("marker_snapshots_m")
        return d


def drag(
    fiber: FiberConfig,
    model: FiberModelConfig,
    params: FiberParams | None = None,
    drag_m: float = 0.30,
    compress_m: float = 0.20,
    speed_m_s: float = 0.10,
    rest_s: float = 3.0,
    rest_delay_s: float = 1.0,
    rest_window_s: float = 1.0,
    accel_m_s2: float = 1.0,
    snapshot_times_s: tuple[float, ...] = (),
) -> DragResult:
    """Drag the held end ``drag_m`` along +y, then ``compress_m`` along -x (towards the clip), then hold still.

    The fiber starts at rest as a flat circular arc (chord 0.75 L along +x, clip at the origin) on a table with
    gravity, the clip holding position and tangent, the free end clamped (position + orientation) to the chain's
    driven world clamp (``attach_end(-1, -1)`` + ``move_world_clamp``, as the rig drives it). Each leg is a trapezoidal velocity profile (``accel_m_s2``, cruise at ``speed_m_s``) that
    starts and ends at rest, like an arm; an instantaneous velocity jump (infinite acceleration) would make the
    clamp lag by ~0.5 mm for a few steps, since the inflated rotational inertia of the end segment resists it.
    """
    _check_length(fiber)
    params = params or nominal_params(fiber)
    dt = 1.0 / model.physics_hz
    client = _world(dt, gravity=True)
    try:
        _table(client)
        r = 0.5 * params.diameter_m
        L = params.length_m
        chain = FiberChain(client, fiber, model, params, arc_nodes(L, 0.75 * L, 8 * model.segments, r), dt)
        end0, q0 = chain.end_pose_world()
        chain.attach_end(-1, -1)  # the driven world clamp, as the rig uses it
        # settle on the table before the motion starts
        for _ in range(int(0.5 / dt)):
            chain.apply_forces()
            p.stepSimulation(physicsClientId=client)
        t_acc = speed_m_s / accel_m_s2
        t1 = drag_m / speed_m_s + t_acc
        t2 = t1 + compress_m / speed_m_s + t_acc

        def leg(t: float, dist: float) -> tuple[float, float]:
            """Trapezoidal profile: (distance, speed) at time t of a leg of length dist (ends at rest)."""
            T = dist / speed_m_s + t_acc
            t = min(max(t, 0.0), T)
            if t < t_acc:
                return 0.5 * accel_m_s2 * t * t, accel_m_s2 * t
            if t > T - t_acc:
                tr = T - t
                return dist - 0.5 * accel_m_s2 * tr * tr, accel_m_s2 * tr
            return 0.5 * accel_m_s2 * t_acc**2 + speed_m_s * (t - t_acc), speed_m_s

        t_end = t2 + rest_s
        n_steps = int(round(t_end / dt))
        finite = True
        max_gap = 0.0
        max_clamp = 0.0
        max_z = -math.inf
        min_z = math.inf
        snaps: dict[str, np.ndarray] = {}
        marks = {
            "a0": t2 + rest_delay_s,
            "a1": t2 + rest_delay_s + rest_window_s,
            "b0": t_end - rest_window_s,
        }
        shots: dict[float, np.ndarray] = {}
        t_wall = time.perf_counter()
        k = 0
        for k in range(1, n_steps + 1):
            t = k * dt
            for ts in snapshot_times_s:
                if ts not in shots and t >= ts - 0.5 * dt:
                    shots[ts] = chain.marker_positions_m()
            if t <= t1:
                pos = end0 + np.array([0.0, leg(t, drag_m)[0], 0.0])
            elif t <= t2:
                pos = end0 + np.array([-leg(t - t1, compress_m)[0], drag_m, 0.0])
            else:
                pos = end0 + np.array([-compress_m, drag_m, 0.0])
            chain.move_world_clamp(pos, q0)  # where the gripper is at the end of this step
            chain.apply_forces()
            p.stepSimulation(physicsClientId=client)
            nodes = chain.node_positions_m()
            if not np.all(np.isfinite(nodes)):
                finite = False
                break
            max_gap = max(max_gap, chain.max_joint_gap_m())
            max_clamp = max(max_clamp, chain.attachment_error_m())
            max_z = max(max_z, float(nodes[:, 2].max()))
            min_z = min(min_z, float(nodes[:, 2].min()))
            for key, tm in marks.items():
                if key not in snaps and t >= tm - 0.5 * dt:
                    snaps[key] = nodes
        snaps.setdefault("b1", chain.node_positions_m())
        wall = time.perf_counter() - t_wall

        def rate(a: str, b: str, span: float) -> float:
            if a not in snaps or b not in snaps:
                return math.inf
            return float(np.max(np.linalg.norm(snaps[b] - snaps[a], axis=1))) / span

        return DragResult(
            drag_m=drag_m,
            compress_m=compress_m,
            speed_m_s=speed_m_s,
            accel_m_s2=accel_m_s2,
            finite=finite,
            max_joint_gap_m=max_gap if finite else math.inf,
            max_clamp_error_m=max_clamp if finite else math.inf,
            max_lift_m=max_z - r,
            min_height_m=min_z,
            creep_m_s=rate("a0", "a1", rest_window_s) if finite else math.inf,
            creep_final_m_s=rate("b0", "b1", rest_window_s) if finite else math.inf,
            rest_s=rest_s,
            steps=k,
            ms_per_step=1e3 * wall / max(k, 1),
            snapshot_times_s=tuple(ts for ts in snapshot_times_s if ts in shots),
            marker_snapshots_m=tuple(shots[ts] for ts in snapshot_times_s if ts in shots),
        )
    finally:
        p.disconnect(client)


def drag_phase_times(drag_m: float = 0.30, compress_m: float = 0.20, speed_m_s: float = 0.10, accel_m_s2: float = 1.0) -> tuple:
    """Instants of the drag scene worth comparing: 1 s in, end of the drag, 1 s later, end of the push (s)."""
    t_acc = speed_m_s / accel_m_s2
    t1 = drag_m / speed_m_s + t_acc
    t2 = t1 + compress_m / speed_m_s + t_acc
    return (1.0, t1, t1 + 1.0, t2)


@dataclass(frozen=True)
class ConvergenceResult:
    """Marker positions of the drag scene for ``model`` against a fine reference chain. SI units."""

    segments: int
    physics_hz: float
    contact_every: int
    reference_segments: int
    reference_physics_hz: float
    times_s: tuple
    max_marker_error_m: tuple  # per instant: largest marker distance to the reference
    worst_marker_error_m: float

    def as_dict(self) -> dict:
        return asdict(self)


def convergence(
    fiber: FiberConfig, model: FiberModelConfig, reference_segments: int = 30, reference_physics_hz: float = 960.0
) -> ConvergenceResult:
    """How far the drag scene's markers are from a finer chain (more segments, higher rate, every segment in contact).

    The reference shares the modelling (inflated inertia at its own rate, same damping), so this measures
    discretisation error, not the gap to a real fiber. Nominal fiber parameters, same clamp path.
    """
    times = drag_phase_times() + (drag_phase_times()[-1] + 2.0,)
    ref_model = model.model_copy(update={"segments": reference_segments, "physics_hz": reference_physics_hz, "contact_every": 1})
    ref = drag(fiber, ref_model, rest_s=2.5, snapshot_times_s=times)
    res = drag(fiber, model, rest_s=2.5, snapshot_times_s=times)
    errs = tuple(float(np.max(np.linalg.norm(a - b, axis=1))) for a, b in zip(res.marker_snapshots_m, ref.marker_snapshots_m))
    return ConvergenceResult(
        segments=model.segments,
        physics_hz=model.physics_hz,
        contact_every=model.contact_every,
        reference_segments=reference_segments,
        reference_physics_hz=reference_physics_hz,
        times_s=res.snapshot_times_s,
        max_marker_error_m=errs,
        worst_marker_error_m=max(errs) if errs else math.inf,
    )


@dataclass(frozen=True)
class SlideResult:
    """A short fiber piece on the table pushed along its axis by F = force_ratio * mu m g, then released. SI units."""

    friction: float
    force_ratio: float
    direction_deg: float
    push_s: float
    push_displacement_m: float
    accel_m_s2: float  # fitted acceleration while pushed (0 when sticking)
    expected_accel_m_s2: float  # max(0, (force_ratio - 1) mu g)
    release_speed_m_s: float
    decel_m_s2: float  # measured Coulomb deceleration after release (nan when it never slid)
    expected_decel_m_s2: float  # mu g
    stop_distance_m: float  # sliding distance from release to rest
    expected_stop_distance_m: float  # v^2 / (2 mu g)

    def as_dict(self) -> dict:
        return asdict(self)


def slide(
    fiber: FiberConfig,
    model: FiberModelConfig,
    force_ratio: float,
    push_s: float = 0.5,
    piece_segments: int = 2,
    direction_deg: float = 0.0,
) -> SlideResult:
    """Coulomb friction of a short free fiber piece (one segment length of ``model``, split in ``piece_segments``).

    The piece is a `FiberChain` without a clip (same friction set-up as the rig's fiber) lying along +x on a table
    of friction 1; a horizontal force proportional to each segment's weight pushes it for ``push_s`` in the table
    direction ``direction_deg`` from +x (45 deg checks that friction is isotropic: Bullet's cone friction, the
    default; with ``enableConeFriction=0`` the pyramid lets a diagonal push of up to sqrt(2) mu m g stick, measured).
    Displacements, speeds and accelerations are measured along the push direction.
    """
    if not (math.isfinite(force_ratio) and force_ratio >= 0.0):
        raise CoilerError(f"slide: force ratio must be a finite number >= 0, got {force_ratio}")
    dt = 1.0 / model.physics_hz
    piece_len = fiber.length_m / model.segments * piece_segments / 2.0
    piece = fiber.model_copy(update={"length_m": piece_len, "n_markers": 2})
    params = nominal_params(piece)
    client = _world(dt, gravity=True)
    try:
        _table(client)
        r = 0.5 * piece.diameter_m
        m = model.model_copy(update={"segments": piece_segments})
        chain = FiberChain(client, piece, m, params, _straight_nodes(piece_len, piece_segments, r), dt, fixed_start=False)
        links = chain._links
        seg_mass = chain.segment_mass_kg
        mu = params.friction
        f_seg = force_ratio * mu * seg_mass * G_M_S2
        for _ in range(int(0.3 / dt)):  # settle onto the table
            chain.apply_forces()
            p.stepSimulation(physicsClientId=client)

        u = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg)), 0.0])

        def centre() -> float:
            return float(chain.node_positions_m().mean(axis=0) @ u)

        x0 = centre()
        n_push = int(round(push_s / dt))
        ts, xs = [], []
        for k in range(1, n_push + 1):
            chain.apply_forces()
            starts, rots = chain.segment_frames()
            coms = starts + rots[:, :, 2] * (0.5 * chain.segment_length_m)
            for li, com in zip(links, coms):
                p.applyExternalForce(chain.body_id, li, (f_seg * u).tolist(), com.tolist(), p.WORLD_FRAME, physicsClientId=client)
            p.stepSimulation(physicsClientId=client)
            ts.append(k * dt)
            xs.append(centre() - x0)
        ts_a, xs_a = np.asarray(ts), np.asarray(xs)
        disp = float(xs_a[-1])
        # x = x0' + v0' t + a t^2 / 2 fitted over the second half of the push (after contact transients)
        half = ts_a > 0.5 * push_s
        accel = 2.0 * float(np.polyfit(ts_a[half], xs_a[half], 2)[0]) if disp > 1e-6 else 0.0
        v_rel = float((chain.segment_velocities_m_s() @ u).mean())
        # release: coast to rest
        x_rel = centre()
        vs = []
        for _ in range(int(round(max(1.0, 3.0 * v_rel / (mu * G_M_S2 + 1e-12)) / dt)) if v_rel > 1e-4 else 0):
            chain.apply_forces()
            p.stepSimulation(physicsClientId=client)
            vs.append(float((chain.segment_velocities_m_s() @ u).mean()))
            if vs[-1] < 1e-5:
                break
        if len(vs) > 4:
            v_a = np.asarray(vs)
            moving = v_a > 0.2 * v_rel
            tt = np.arange(1, len(vs) + 1) * dt
            decel = -float(np.polyfit(tt[moving], v_a[moving], 1)[0]) if moving.sum() > 3 else math.nan
        else:
            decel = math.nan
        stop = centre() - x_rel
        return SlideResult(
            friction=mu,
            force_ratio=force_ratio,
            direction_deg=direction_deg,
            push_s=push_s,
            push_displacement_m=disp,
            accel_m_s2=accel,
            expected_accel_m_s2=max(0.0, (force_ratio - 1.0) * mu * G_M_S2),
            release_speed_m_s=v_rel,
            decel_m_s2=decel,
            expected_decel_m_s2=mu * G_M_S2,
            stop_distance_m=stop,
            expected_stop_distance_m=v_rel**2 / (2.0 * mu * G_M_S2),
        )
    finally:
        p.disconnect(client)


@dataclass(frozen=True)
class CostResult:
    """Wall time of the fiber physics alone (apply_forces + stepSimulation), fiber on a table being dragged."""

    segments: int
    physics_hz: float
    steps: int
    ms_per_step: float  # wall time, median over blocks of 48 steps
    cpu_ms_per_step: float  # process CPU time, median over blocks (robust to other jobs on a shared machine)
    ms_per_simulated_s: float  # cpu_ms_per_step * physics_hz
    real_time_factor: float  # simulated time / CPU time (fiber only)
    apply_forces_ms: float  # median wall time share of apply_forces per step

    def as_dict(self) -> dict:
        return asdict(self)


def step_cost(fiber: FiberConfig, model: FiberModelConfig, seconds: float = 3.0, solver_iterations: int = 10) -> CostResult:
    """Time the fiber's physics while its held end moves over the table in a slow circle (contacts, friction, clamp)."""
    _check_length(fiber)
    params = nominal_params(fiber)
    dt = 1.0 / model.physics_hz
    client = _world(dt, gravity=True)
    try:
        p.setPhysicsEngineParameter(numSolverIterations=solver_iterations, physicsClientId=client)
        _table(client)
        L = params.length_m
        chain = FiberChain(client, fiber, model, params, arc_nodes(L, 0.75 * L, 8 * model.segments, 0.5 * params.diameter_m), dt)
        end0, q0 = chain.end_pose_world()
        chain.attach_end(-1, -1)
        n = int(round(seconds / dt))
        block = 48
        radius, w = 0.05, 2.0  # m, rad/s: 0.1 m/s along a circle
        per_block, per_apply, per_cpu = [], [], []
        t_block = t_apply = 0.0
        c_block = time.process_time()
        for k in range(1, n + 1):
            t = k * dt
            s = min(1.0, t)  # ease in over the first second
            pos = end0 + s * radius * np.array([math.cos(w * t) - 1.0, math.sin(w * t), 0.0])
            chain.move_world_clamp(pos, q0)
            t0 = time.perf_counter()
            chain.apply_forces()
            t1 = time.perf_counter()
            p.stepSimulation(physicsClientId=client)
            t2 = time.perf_counter()
            t_block += t2 - t0
            t_apply += t1 - t0
            if k % block == 0:
                c_now = time.process_time()
                per_cpu.append((c_now - c_block) / block)  # includes the clamp target's small numpy work per step
                per_block.append(t_block / block)
                per_apply.append(t_apply / block)
                t_block = t_apply = 0.0
                c_block = time.process_time()
        ms = 1e3 * float(np.median(per_block))
        cpu = 1e3 * float(np.median(per_cpu))
        return CostResult(
            segments=model.segments,
            physics_hz=model.physics_hz,
            steps=n,
            ms_per_step=ms,
            cpu_ms_per_step=cpu,
            ms_per_simulated_s=cpu * model.physics_hz,
            real_time_factor=1e3 / (cpu * model.physics_hz),
            apply_forces_ms=1e3 * float(np.median(per_apply)),
        )
    finally:
        p.disconnect(client)
