"""Synthetic predictor data from a small self-contained planar fiber simulator, for development and tests (not the rig).

Why it exists: the predictor (model, loss, training, evaluation, export) must be buildable and testable
without the PyBullet rig. This generator produces data with the same layout the rig gives — 13
keypoints from the clip (node 0, fixed) to the gripper (last node, driven by the planar gripper twist
(vx, vy m/s, wz rad/s), table frame, 10 Hz zero-order hold) — from a documented, deterministic model.

Model: the one discrete rod, `controllers.rod3d.Rod3DSim` (numpy backend), lying on the table: bending, real-EA
stretching, gravity, the unilateral table contact with regularised Coulomb friction, Rayleigh damping and drag, both
ends clamped (the clip along +x, the gripper along its yaw), no twist (an in-plane fiber whose ends turn about z stays
untwisted) — the same rod and material mapping (`coiler.core.rod_material`) the `pure_physical` controller predicts
with. This module only adds what data generation needs: random initial shapes (`initial_state`), the random gripper
twists and the noise.

Gripper motion: `TwistProcess` — per trajectory a smooth random twist (first-order autoregressive, 10 Hz)
plus a pull toward random goal poses, with random holds, limited speed, and a workspace guard that keeps the gripper-to-clip distance within
[0.35, 0.88]·L and the gripper yaw within ±1.2 rad of the clip→gripper direction — the fiber is never
overstretched. Perceived keypoints = truth + N(0, noise_m²) i.i.d. per marker and tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coiler.core.geometry import yaw_quat
from coiler.core.rod_material import DAMPING_S_PER_RATIO, RodMaterial, rod_material
from coiler.core.schemas import FiberConfig
from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, DatasetMeta, Trajectory

SUB = 3  # rod nodes per marker interval
SUBSTEPS = 10  # linearly implicit substeps per 0.1 s tick


@dataclass(frozen=True)
class SyntheticFiber:
    """One simulated fiber: the rod material of a fiber file with its drawn scales (`coiler.core.rod_material`)."""

    material: RodMaterial
    n_markers: int = 13

    @property
    def length_m(self) -> float:
        return float(self.material.length_m)

    def as_dict(self) -> dict:
        """The dataset's per-trajectory fiber record (SI; the damping as the file's damping ratio)."""
        m = self.material
        return {"length_m": self.length_m, "bending_stiffness_nm2": m.bending_stiffness_nm2,
                "mass_per_length_kg_m": m.mass_per_length_kg_m, "friction": m.friction,
                "damping_ratio": m.damping_s / DAMPING_S_PER_RATIO, "n_markers": self.n_markers}


def fiber_for(cfg: FiberConfig, stiffness_scale: float = 1.0, friction: float | None = None,
              damping_scale: float = 1.0, length_m: float | None = None) -> SyntheticFiber:
    """The simulated fiber of a fiber file, optionally with scaled stiffness / damping, another friction or length."""
    return SyntheticFiber(rod_material(cfg, stiffness_scale=stiffness_scale, friction=friction,
                                       damping_scale=damping_scale, length_m=length_m), cfg.n_markers)


class TableRod:
    """B fibers of one length and marker count on the table as `Rod3DSim` rods (planar twists in, planar poses out).

    Node layout (padded, n = S + 3): [ghost_clip, 0, …, S, ghost_gripper], S = (n_markers − 1)·SUB equal segments of
    h = L/S at z = the fiber radius; marker k on node 1 + SUB·k. The clip holds node 0 at the origin along +x.
    """

    def __init__(self, fibers: list[SyntheticFiber]):
        from controllers.rod3d import Rod3DParams, Rod3DSim, RodState  # loads torch: not at import (rig_collect uses this module)

        self._state = RodState
        lengths = {round(f.length_m, 12) for f in fibers}
        markers = {f.n_markers for f in fibers}
        if len(lengths) != 1 or len(markers) != 1:
            raise ValueError("a batch must share length and marker count")
        self.B, self.L, self.n_markers = len(fibers), fibers[0].length_m, fibers[0].n_markers
        self.S = (self.n_markers - 1) * SUB
        self.h = self.L / self.S
        self.n_nodes = self.S + 3
        self.marker_index = 1 + np.arange(self.n_markers) * SUB
        mats = [f.material for f in fibers]
        params = Rod3DParams(
            bending_stiffness_nm2=np.array([m.bending_stiffness_nm2 for m in mats]),
            torsional_stiffness_nm2=np.array([m.torsional_stiffness_nm2 for m in mats]),
            axial_stiffness_n=np.array([m.axial_stiffness_n for m in mats]),
            mass_per_length_kg_m=np.array([m.mass_per_length_kg_m for m in mats]),
            friction=np.array([m.friction for m in mats]), damping_s=np.array([m.damping_s for m in mats]),
            radius_m=float(mats[0].radius_m))
        self.radius = float(mats[0].radius_m)
        self.sim = Rod3DSim(np.full(self.S, self.h), params, self.B, substeps=SUBSTEPS, table_z_m=0.0, twist=False,
                            backend="numpy")

    def state(self, nodes_xy: np.ndarray, pose: np.ndarray) -> Any:
        """A rod state at rest from the centreline nodes (B, S + 1, 2) m and the gripper poses (B, 3)."""
        B, h = self.B, self.h
        tan = np.zeros((B, 2, 3))
        tan[:, 0, 0] = 1.0
        tan[:, 1, 0], tan[:, 1, 1] = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        x = np.zeros((B, self.n_nodes, 3))
        x[:, 1:-1, :2] = nodes_xy
        x[:, :, 2] = self.radius
        x[:, 0] = x[:, 1] - h * tan[:, 0]
        x[:, -1] = x[:, -2] + h * tan[:, 1]
        return self._state(x=x, v=np.zeros_like(x), grip_m=x[:, [1, -2]].copy(), tangent=tan, twist_rad=np.zeros(B))

    def step(self, state: Any, pose: np.ndarray, twist: np.ndarray, dt: float) -> tuple[Any, np.ndarray]:
        """Advance by dt under constant planar gripper twists (B, 3) = (vx, vy, ωz); returns (state, new poses)."""
        u12 = np.zeros((self.B, 12))
        u12[:, 6:8], u12[:, 11] = twist[:, :2], twist[:, 2]  # arm 0 = the clip (still), arm 1 = the gripper
        return self.sim.step(state, u12, dt, inertia=True), pose + dt * twist

    def markers(self, state: Any) -> np.ndarray:
        """Marker positions (B, N, 2) m."""
        return state.x[:, self.marker_index, :2]


@dataclass(frozen=True)
class MotionLimits:
    """Random gripper-twist process (table frame, 10 Hz zero-order hold)."""

    speed_max_m_s: float = 0.08
    yaw_rate_max_rad_s: float = 0.6
    sigma_v_m_s: float = 0.05
    sigma_w_rad_s: float = 0.35
    correlation: float = 0.85
    hold_probability: float = 0.04
    dist_min_frac: float = 0.35
    dist_max_frac: float = 0.88
    yaw_dev_max_rad: float = 1.2
    y_min_m: float | None = None  # keep the gripper at y >= y_min (the rig's working half-plane), None = free
    goal_gain_1_s: float = 0.6  # pull toward a random goal pose, re-drawn every goal_ticks
    goal_ticks: tuple[int, int] = (15, 40)


@dataclass
class Trajectories:
    """Output of `simulate`: B trajectories of T ticks (index 0 = initial state).

    keypoints_true_m / keypoints_m: (B, T, N, 2); controls: (B, T, 3) twist applied from tick t to t+1
    (the last row is zero, unused); gripper_pose: (B, T, 3) (x, y m, yaw rad), table frame.
    """

    keypoints_true_m: np.ndarray
    keypoints_m: np.ndarray
    controls: np.ndarray
    gripper_pose: np.ndarray
    dt_s: float
    fibers: list[SyntheticFiber] = field(default_factory=list)


def initial_state(sim: TableRod, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random smooth initial shapes (end-to-end distance in [0.5, 0.85] L), clip at the origin along +x.

    Returns centreline node positions (B, S + 1, 2) and gripper poses (B, 3).
    """
    B, S, h = sim.B, sim.S, sim.h
    x = np.zeros((B, S + 1, 2))
    pose = np.zeros((B, 3))
    s = (np.arange(S) + 0.5) / S
    for b in range(B):
        for _ in range(200):
            a = rng.normal(0.0, 1.0, 4) * np.array([1.2, 1.5, 1.0, 0.6])
            kappa = (a[0] + a[1] * np.cos(math.pi * s) + a[2] * np.sin(2 * math.pi * s) + a[3] * np.cos(3 * math.pi * s)) / sim.L
            theta = np.concatenate([[0.0], np.cumsum(kappa * h)])[:-1] + 0.5 * kappa * h
            pts = np.concatenate([[[0.0, 0.0]], np.cumsum(h * np.stack([np.cos(theta), np.sin(theta)], 1), 0)])
            dist = np.linalg.norm(pts[-1])
            if 0.5 * sim.L <= dist <= 0.85 * sim.L and np.all(pts[:, 0] > -0.05 * sim.L):
                break
        x[b] = pts
        yaw = theta[-1] + 0.5 * kappa[-1] * h
        pose[b] = (pts[-1, 0], pts[-1, 1], yaw)
    return x, pose


def _guard_twist(u: np.ndarray, pose: np.ndarray, L: float, lim: MotionLimits, dt: float) -> np.ndarray:
    """Steer a proposed twist (B, 3) so the gripper stays in the safe annulus and the yaw stays moderate."""
    u = u.copy()
    p = pose[:, :2]
    dist = np.linalg.norm(p, axis=1)
    radial = p / np.maximum(dist, 1e-9)[:, None]
    p_next = p + dt * u[:, :2]
    d_next = np.linalg.norm(p_next, axis=1)
    vr = np.sum(u[:, :2] * radial, axis=1)
    too_far = d_next > lim.dist_max_frac * L
    too_near = d_next < lim.dist_min_frac * L
    # remove the offending radial component and add a small restoring one
    u[too_far, :2] -= (np.maximum(vr[too_far], 0.0) + 0.02)[:, None] * radial[too_far]
    u[too_near, :2] -= (np.minimum(vr[too_near], 0.0) - 0.02)[:, None] * radial[too_near]
    if lim.y_min_m is not None:  # the working half-plane
        below = p_next[:, 1] < lim.y_min_m
        u[below, 1] = np.maximum(u[below, 1], 0.02)
    else:  # stay on the +x side of the clip
        behind = p_next[:, 0] < 0.05 * L
        u[behind, 0] = np.maximum(u[behind, 0], 0.02)
    chord = np.arctan2(p[:, 1], p[:, 0])
    dev = (pose[:, 2] - chord + math.pi) % (2 * math.pi) - math.pi
    over = np.abs(dev + dt * u[:, 2]) > lim.yaw_dev_max_rad
    u[over, 2] = -np.sign(dev[over]) * 0.2
    speed = np.linalg.norm(u[:, :2], axis=1)
    scale = np.minimum(1.0, lim.speed_max_m_s / np.maximum(speed, 1e-12))
    u[:, :2] *= scale[:, None]
    u[:, 2] = np.clip(u[:, 2], -lim.yaw_rate_max_rad_s, lim.yaw_rate_max_rad_s)
    return u


class TwistProcess:
    """The random gripper-twist process (batched over B grippers), shared by the synthetic and the rig collectors.

    u(t) = clip(goal pull + AR(1) noise) with holds: the AR(1) part u ← a·u + √(1−a²)·σ·ξ makes it smooth;
    a proportional pull toward a goal pose drawn uniformly in the safe annulus (distance [0.4, 0.85]·L, polar
    angle in the allowed half-plane, yaw = chord direction ± 0.8 rad), re-drawn every 15–40 ticks, spreads
    the samples over the workspace (curled and stretched shapes) instead of piling up at the guard; random
    holds (zero twist, 3–10 ticks) give rest samples; `_guard_twist` enforces the limits last.
    """

    def __init__(self, B: int, L: float, lim: MotionLimits, rng: np.random.Generator, dt_s: float = 0.1):
        self.B, self.L, self.lim, self.rng, self.dt = B, L, lim, rng, dt_s
        self.scale = np.array([lim.sigma_v_m_s, lim.sigma_v_m_s, lim.sigma_w_rad_s])
        self.u = rng.normal(0.0, 1.0, (B, 3)) * self.scale
        self.hold = np.zeros(B, dtype=int)
        self.goal = np.zeros((B, 3))
        self.goal_left = np.zeros(B, dtype=int)

    def _draw_goals(self, idx: np.ndarray) -> None:
        n = len(idx)
        r = self.rng.uniform(0.4, 0.85, n) * self.L
        lo = 0.15 if self.lim.y_min_m is not None else -1.2
        ang = self.rng.uniform(lo, 2.2, n)
        self.goal[idx, 0] = r * np.cos(ang)
        self.goal[idx, 1] = r * np.sin(ang)
        self.goal[idx, 2] = ang + self.rng.uniform(-0.8, 0.8, n)
        self.goal_left[idx] = self.rng.integers(self.lim.goal_ticks[0], self.lim.goal_ticks[1] + 1, n)

    def step(self, pose: np.ndarray) -> np.ndarray:
        """Next twist (B, 3) for gripper poses (B, 3) = (x, y m, yaw rad)."""
        lim, a = self.lim, self.lim.correlation
        due = np.flatnonzero(self.goal_left <= 0)
        if len(due):
            self._draw_goals(due)
        self.goal_left -= 1
        self.u = a * self.u + math.sqrt(1 - a * a) * self.rng.normal(0.0, 1.0, (self.B, 3)) * self.scale
        pull = np.zeros((self.B, 3))
        pull[:, :2] = lim.goal_gain_1_s * (self.goal[:, :2] - pose[:, :2])
        pull[:, 2] = lim.goal_gain_1_s * ((self.goal[:, 2] - pose[:, 2] + math.pi) % (2 * math.pi) - math.pi)
        start = (self.hold == 0) & (self.rng.random(self.B) < lim.hold_probability)
        self.hold[start] = self.rng.integers(3, 11, start.sum())
        cmd = np.where((self.hold > 0)[:, None], 0.0, pull + self.u)
        self.hold = np.maximum(self.hold - 1, 0)
        return _guard_twist(cmd, pose, self.L, lim, self.dt)



def simulate(fibers: list[SyntheticFiber], n_ticks: int, seed: int, dt_s: float = 0.1, noise_m: float = 5e-4,
             limits: MotionLimits | None = None, settle_ticks: int = 5) -> Trajectories:
    """Simulate B = len(fibers) trajectories of ``n_ticks`` transitions (n_ticks + 1 states) with random twists.

    Deterministic for a given seed. The first ``settle_ticks`` ticks (zero twist, not recorded) let the
    random initial shape settle under the physics.
    """
    lim = limits or MotionLimits()
    rng = np.random.default_rng(seed)
    sim = TableRod(fibers)
    nodes, pose = initial_state(sim, rng)
    state = sim.state(nodes, pose)
    zero = np.zeros((sim.B, 3))
    for _ in range(settle_ticks):
        state, pose = sim.step(state, pose, zero, dt_s)
    B, N = sim.B, sim.n_markers
    kp = np.zeros((B, n_ticks + 1, N, 2))
    ctrl = np.zeros((B, n_ticks + 1, 3))
    poses = np.zeros((B, n_ticks + 1, 3))
    process = TwistProcess(B, sim.L, lim, rng, dt_s)
    for t in range(n_ticks + 1):
        kp[:, t] = sim.markers(state)
        poses[:, t] = pose
        if t == n_ticks:
            break
        cmd = process.step(pose)
        ctrl[:, t] = cmd
        state, pose = sim.step(state, pose, cmd, dt_s)
    noisy = kp + rng.normal(0.0, noise_m, kp.shape)
    return Trajectories(keypoints_true_m=kp, keypoints_m=noisy, controls=ctrl, gripper_pose=poses, dt_s=dt_s, fibers=list(fibers))


def make_dataset(cfg: FiberConfig, n_trajectories: int, n_ticks: int, seed: int, noise_m: float = 5e-4,
                 randomize: bool = True, stiffness_scale: float = 1.0, friction: float | None = None,
                 length_m: float | None = None, command: str = "", batch: int = 32):
    """Synthetic trajectories in the dataset format: returns (DatasetMeta, {name: Trajectory}).

    With ``randomize`` each trajectory draws friction, stiffness and damping scales from the fiber's
    randomisation ranges (domain randomisation, as the rig does: every range a scale of the nominal value, so
    friction = μ × friction_scale); ``stiffness_scale``, ``friction`` and ``length_m`` override the nominal fiber
    (used to make an 'untrained fiber'; the scales then apply around the overridden values).
    """
    rng = np.random.default_rng(seed)
    rz = cfg.randomization
    mu0 = cfg.friction if friction is None else friction  # the nominal μ the friction scale multiplies
    if randomize:
        cfg.friction_range(mu0)  # the drawn μ must stay within [0, 2] (one-line ConfigError)
    fibers: list[SyntheticFiber] = []
    for _ in range(n_trajectories):
        if randomize:
            fibers.append(fiber_for(
                cfg, stiffness_scale=stiffness_scale * rng.uniform(rz.stiffness_scale.low, rz.stiffness_scale.high),
                friction=mu0 * rng.uniform(rz.friction_scale.low, rz.friction_scale.high),
                damping_scale=rng.uniform(rz.damping_scale.low, rz.damping_scale.high), length_m=length_m))
        else:
            fibers.append(fiber_for(cfg, stiffness_scale=stiffness_scale, friction=friction, length_m=length_m))
    nominal = fiber_for(cfg, stiffness_scale=stiffness_scale, friction=friction, length_m=length_m)
    N = cfg.n_markers
    trajs = {}
    for a in range(0, n_trajectories, batch):
        chunk = fibers[a:a + batch]
        tr = simulate(chunk, n_ticks, seed=int(rng.integers(2**31)), noise_m=noise_m)
        for b in range(len(chunk)):
            pose = np.zeros((n_ticks + 1, 1, 7))
            pose[:, 0, :2] = tr.gripper_pose[b, :, :2]
            pose[:, 0, 3:] = yaw_quat(tr.gripper_pose[b, :, 2])
            trajs[f"traj_{a + b:05d}"] = Trajectory(keypoints_m=tr.keypoints_m[b], keypoints_true_m=tr.keypoints_true_m[b],
                                                    controls=tr.controls[b], gripper_pose=pose, fiber=chunk[b].as_dict())
    fiber_meta = dict(nominal.as_dict(), name=cfg.name, generator="coiler.predictor.synthetic")
    meta = DatasetMeta(N=N, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,),
                       control_layout=({"node": N - 1, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                       control_names=tuple(PLANAR_CONTROL_NAMES), control_frame="table", fiber=fiber_meta, seed=seed,
                       command=command, source="synthetic", perception=f"truth + N(0, {noise_m} m) per marker")
    return meta, trajs
