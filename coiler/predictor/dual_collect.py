"""Training data from the two-arm PyBullet cell: random smooth 12-D twists through the same motion stack as the loop.

Per trajectory i (rig seed seed·100003 + i; random stream from (seed, i) alone, so a trajectory does not depend on the
others or on how `coiler collect --cell dual --workers N` shares them out): the `sim_rig.dual.DualArmRig` resets (the
fiber hanging between both tools, its parameters drawn from the fiber's ranges when ``randomize``), then at 10 Hz
`DualTwistProcess` draws u = [arm 0 twist, arm 1 twist] (smooth AR(1) noise + a pull toward random goal poses of both
tools + holds) and `dual_guard` steers it away from the cell's limits: gripper-to-gripper distance within
[dist_min_frac, dist_max_frac]·L (never overstretched, tools apart), both TCPs above ``z_min_m`` and inside the box,
each on its own side of the mid-plane, clear of both bases, each tool axis within ``cone_rad`` of its start direction.
The twist goes to `controllers.motion.LockstepMotion` at the servo rate, ``rig.command_arms`` in lockstep.

Recorded per tick t (before applying u(t)): the true markers (N, 3) from `Truth` (evaluation only), the perceived ones,
u(t) and both TCP poses from the joint states + forward kinematics (what a real cell records). Perception:
- ``"camera"`` (default): every camera of the cell rendered (``capture_views``) and the calibrated two-view sensor of
  `coiler.dual_perception.make_dual_sensor`, exactly as in the loop, anchored at both kinematic TCP positions; per-marker
  confidences stored (0 = hidden in both views, the tracker's fill-in). A ``lost`` tick cuts the recording: the pieces
  become separate trajectories of one ``rollout`` (same split), each kept if it has >= ``min_ticks`` ticks.
- ``"noise"``: truth + N(0, noise_m²) per coordinate (no rendering).
A trajectory is cut short (kept if >= ``min_ticks`` ticks) when the rig refuses a command, the motion faults or a
gripper slips. Dataset layout: d = 3, n_u = 12, no fixed node, control groups node 0 <- inputs 0..5 and node N−1 <-
inputs 6..11 (kind ``spatial_twist``), gravity (0, 0, −g) in the table frame (z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from coiler.core.config import config_root, load
from coiler.core.constants import G_M_S2
from coiler.core.errors import CoilerError
from coiler.core.schemas import FiberConfig
from coiler.core.types import DUAL_TWIST
from coiler.dual_perception import make_dual_sensor
from coiler.predictor.dataset import DatasetMeta
from coiler.predictor.rig_collect import _trajectory_rng, drawn_fiber_params, gather_trajectories, split_recording
from coiler.servo import stream_twist
from controllers.config import MotionConfig
from controllers.motion import LockstepMotion

SPATIAL_TWIST_KIND = "spatial_twist"


def dual_control_layout(N: int) -> tuple[dict, dict]:
    """The two-arm layout: node 0 <- inputs 0..5 (arm 0's twist), node N−1 <- inputs 6..11 (arm 1's)."""
    return ({"node": 0, "inputs": list(range(6)), "kind": SPATIAL_TWIST_KIND},
            {"node": N - 1, "inputs": list(range(6, 12)), "kind": SPATIAL_TWIST_KIND})


@dataclass(frozen=True)
class DualLimits:
    """The random twist process's limits and the guard's workspace (table frame, m, rad, s)."""

    speed_max_m_s: float = 0.08
    rate_max_rad_s: float = 0.6
    sigma_v_m_s: float = 0.035
    sigma_w_rad_s: float = 0.2
    correlation: float = 0.85
    hold_probability: float = 0.04
    goal_gain_1_s: float = 1.0
    goal_ticks: tuple[int, int] = (20, 50)
    # Limits chosen against the MPC (configs/controllers/mpc_dual.yaml) and the two-arm tuning tasks tune_dual_{yaw,roll,loop}
    # (never table1_*): tune_dual_loop ends with the grippers 0.128 m = 0.21 L apart and 0.05 m off the mid-plane,
    # tune_dual_roll rolls the tools 0.5 / 0.4 rad and tune_dual_loop pitches them 0.6 rad; the MPC allows 0.10 m = 0.17 L
    # between the tools, 0.02 m off the mid-plane and each tool axis within 0.8 rad of its start.
    dist_min_frac: float = 0.15  # the MPC's floor 0.10 m (0.17 L of 0.6 m) less a margin
    dist_max_frac: float = 0.88
    z_min_m: float = 0.10
    box_min_m: tuple[float, float, float] = (-0.45, 0.0, 0.10)
    box_max_m: tuple[float, float, float] = (0.45, 0.60, 0.60)
    separation_m: float = 0.025  # each TCP at least this far on its own side of x = mid-plane (MPC 0.02; tune_dual_loop 0.05)
    mid_plane_x_m: float = 0.0
    base_xy_m: tuple[tuple[float, float], ...] = ((-0.6, 0.3), (0.6, 0.3))
    base_keepout_m: float = 0.33
    cone_rad: float = 0.8  # tool rotation away from its start orientation: the MPC's cone_half_angle_rad
    goal_cone_rad: float = 0.8  # goal rotations out to the cone (was 0.5: the data never saw the 0.6-0.7 rad the tasks need)
    goal_cone_skew: float = 0.6  # angle = goal_cone·U^skew: skew < 1 puts more goals near the cone's edge (the pull rarely
    # reaches a goal fully; skew 1 = uniform angle)
    goal_dist_frac: tuple[float, float] = (0.16, 0.8)  # down to just above the MPC's floor (tune_dual_loop: 0.21 L)
    goal_dist_skew: float = 2.5  # r = lo + (hi − lo)·U^skew: more short chords (the pull rarely reaches a goal fully)
    goal_azimuth_rad: float = 1.0  # chord direction about the x axis; short chords need a large azimuth (table1_c: 0.98)
    one_arm_goal_probability: float = 0.5  # a new goal moves one arm only (the other holds its pose): decorrelates the arms


def dual_guard(u: np.ndarray, pos_m: np.ndarray, rot_err: np.ndarray, L: float, lim: DualLimits, dt_s: float) -> np.ndarray:
    """The twist u (12,) steered away from the limits for TCP positions pos_m (2, 3) and tool rotations rot_err (2, 3)
    (rotation vectors from each start orientation, table frame): velocity components that would leave a limit within one
    tick are removed (the motion toward the limit, never the motion back), then speeds are clipped."""
    u = np.array(u, float).reshape(2, 6)
    v, w = u[:, :3], u[:, 3:]
    for a in range(2):
        n = np.linalg.norm(v[a])
        if n > lim.speed_max_m_s:
            v[a] *= lim.speed_max_m_s / n
        n = np.linalg.norm(w[a])
        if n > lim.rate_max_rad_s:
            w[a] *= lim.rate_max_rad_s / n
    # gripper-to-gripper distance: remove the relative motion along the chord that crosses a bound
    chord = pos_m[1] - pos_m[0]
    dist = float(np.linalg.norm(chord))
    e = chord / max(dist, 1e-9)
    rate = float(e @ (v[1] - v[0]))
    nxt = dist + rate * dt_s
    if (nxt > lim.dist_max_frac * L and rate > 0) or (nxt < lim.dist_min_frac * L and rate < 0):
        v[0] += 0.5 * rate * e
        v[1] -= 0.5 * rate * e
    lo, hi = np.asarray(lim.box_min_m, float), np.asarray(lim.box_max_m, float)
    lo = lo.copy()
    lo[2] = max(lo[2], lim.z_min_m)
    for a in range(2):
        p = pos_m[a] + v[a] * dt_s
        for k in range(3):
            if (p[k] < lo[k] and v[a, k] < 0) or (p[k] > hi[k] and v[a, k] > 0):
                v[a, k] = 0.0
        side = -1.0 if a == 0 else 1.0  # arm 0 on x < mid, arm 1 on x > mid
        p = pos_m[a] + v[a] * dt_s
        if side * (p[0] - lim.mid_plane_x_m) < lim.separation_m and side * v[a, 0] < 0:
            v[a, 0] = 0.0
        for bx, by in lim.base_xy_m:
            d = pos_m[a, :2] - np.array([bx, by])
            r = float(np.linalg.norm(d))
            p = pos_m[a, :2] + v[a, :2] * dt_s
            if np.linalg.norm(p - np.array([bx, by])) < lim.base_keepout_m and r > 1e-9:
                radial = float(v[a, :2] @ d) / r
                if radial < 0:
                    v[a, :2] -= radial * d / r
        th = float(np.linalg.norm(rot_err[a]))
        if th > 1e-9:
            axis = rot_err[a] / th
            grow = float(w[a] @ axis)
            if th + grow * dt_s > lim.cone_rad and grow > 0:
                w[a] -= grow * axis
    return u.reshape(12)


class DualTwistProcess:
    """The random 12-D twist of the two-arm collector.

    Per arm: u ← a·u + √(1−a²)·σ·ξ (smooth AR(1) noise), plus a proportional pull toward a goal pose — both grip points
    drawn about a random chord centre (distance in ``goal_dist_frac``·L, skewed short by ``goal_dist_skew``, chord within ``goal_azimuth_rad`` of the x axis in azimuth and
    ±0.5 rad in elevation) and each tool rotated by up to ``goal_cone_rad`` from its start — re-drawn every 20–50 ticks,
    so the samples spread over stretched, slack, tilted and twisted shapes; random holds (zero twist, 3–10 ticks) give
    rest samples; `dual_guard` enforces the limits last.

    With probability ``one_arm_goal_probability`` a new goal moves one arm only (the other arm's goal is its current
    pose, its own AR noise goes on): a shared chord centre makes both arms' pulls equal and opposite or equal, and a
    model fitted to such data cannot tell which arm moved the fiber (the first two-arm dataset, with both arms always
    pulled, leaked arm 1's x twist into arm 0's end by up to 0.6 in its fitted constant Jacobian).
    """

    def __init__(self, L: float, lim: DualLimits, rng: np.random.Generator, start_rot: np.ndarray, dt_s: float = 0.1):
        self.L, self.lim, self.rng, self.dt = L, lim, rng, dt_s
        self.start_rot = np.asarray(start_rot, float)  # (2, 3, 3)
        self.scale = np.array([lim.sigma_v_m_s] * 3 + [lim.sigma_w_rad_s] * 3)
        self.u = rng.normal(0.0, 1.0, (2, 6)) * self.scale
        self.hold = 0
        self.goal_pos = np.zeros((2, 3))
        self.goal_rot = np.tile(np.eye(3), (2, 1, 1))
        self.goal_left = 0

    def _draw_goal(self) -> None:
        lim, rng = self.lim, self.rng
        for _ in range(100):
            lo, hi = lim.goal_dist_frac
            r = (lo + (hi - lo) * rng.uniform() ** lim.goal_dist_skew) * self.L
            az, el = rng.uniform(-lim.goal_azimuth_rad, lim.goal_azimuth_rad), rng.uniform(-0.5, 0.5)
            chord = r * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
            centre = np.array([rng.uniform(-0.1, 0.1), rng.uniform(0.15, 0.45), rng.uniform(0.22, 0.5)])
            p = np.stack([centre - 0.5 * chord, centre + 0.5 * chord])
            ok = all(p[a, 2] >= lim.z_min_m + 0.02 and (-1 if a == 0 else 1) * (p[a, 0] - lim.mid_plane_x_m) >= lim.separation_m + 0.005
                     and min(math.dist(p[a, :2], b) for b in lim.base_xy_m) >= lim.base_keepout_m + 0.02 for a in range(2))
            if ok:
                break
        self.goal_pos = p
        for a in range(2):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            self.goal_rot[a] = Rotation.from_rotvec(axis * lim.goal_cone_rad * rng.uniform() ** lim.goal_cone_skew).as_matrix() @ self.start_rot[a]
        self.goal_left = int(rng.integers(lim.goal_ticks[0], lim.goal_ticks[1] + 1))

    def _keep_one_arm(self, pos_m: np.ndarray, rot: np.ndarray) -> None:
        """With ``one_arm_goal_probability``: one arm (drawn) keeps its current pose as its goal."""
        if self.rng.random() < self.lim.one_arm_goal_probability:
            k = int(self.rng.integers(0, 2))
            self.goal_pos[k] = pos_m[k]
            self.goal_rot[k] = rot[k]

    def step(self, pos_m: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Next twist (12,) for TCP positions (2, 3) and tool rotation matrices (2, 3, 3)."""
        lim, a = self.lim, self.lim.correlation
        if self.goal_left <= 0:
            self._draw_goal()
            self._keep_one_arm(pos_m, rot)
        self.goal_left -= 1
        self.u = a * self.u + math.sqrt(1 - a * a) * self.rng.normal(0.0, 1.0, (2, 6)) * self.scale
        pull = np.zeros((2, 6))
        pull[:, :3] = lim.goal_gain_1_s * (self.goal_pos - pos_m)
        for k in range(2):
            pull[k, 3:] = lim.goal_gain_1_s * Rotation.from_matrix(self.goal_rot[k] @ rot[k].T).as_rotvec()  # world-frame rotation to the goal
        if self.hold == 0 and self.rng.random() < lim.hold_probability:
            self.hold = int(self.rng.integers(3, 11))
        cmd = np.zeros((2, 6)) if self.hold > 0 else pull + self.u
        self.hold = max(self.hold - 1, 0)
        err = np.stack([Rotation.from_matrix(rot[k] @ self.start_rot[k].T).as_rotvec() for k in range(2)])
        return dual_guard(cmd.reshape(12), pos_m, err, self.L, lim, self.dt)


@dataclass(frozen=True)
class _Spec:
    """What a collection worker needs (picklable): everything but the trajectory indices."""

    fiber: FiberConfig
    n_ticks: int
    seed: int
    noise_m: float
    randomize: bool
    perception: str
    min_ticks: int


class _Collector:
    """One two-arm rig (+ sensor) that records trajectories by index; `close` releases the rig."""

    def __init__(self, spec: _Spec) -> None:
        from sim_rig.dual import DualArmRig
        from sim_rig.dual_config import load_dual_rig_config, load_dual_robot_config

        self.spec = spec
        self.robots = load_dual_robot_config(None)
        base = load_dual_rig_config(None)
        self.rig = DualArmRig.from_names(fiber=spec.fiber, rig_config=base.model_copy(update={"randomize": spec.randomize}),
                                         robot_config=self.robots)
        try:
            self.motion_cfg = load(MotionConfig, config_root() / "controllers" / "motion.yaml")
            self.sensor = None
            if spec.perception == "camera":
                self.sensor = make_dual_sensor(self.rig)
        except BaseException:
            self.rig.close()
            raise

    def close(self) -> None:
        self.rig.close()

    def trajectory(self, i: int) -> tuple[dict, dict]:
        """Record trajectory i: ({name: Trajectory} (several if lost ticks cut it), stats)."""
        spec, rig, sensor = self.spec, self.rig, self.sensor
        servo_hz = self.robots.arms[0].servo_hz
        servo_steps = int(round(servo_hz * 0.1))
        servo_dt = 1.0 / servo_hz
        N = spec.fiber.n_markers
        rng = _trajectory_rng(spec.seed, i)
        stats = {"cut_short": 0, "ticks": 0, "lost_ticks": 0, "hidden_markers": 0, "guarded_ticks": 0}
        traj_seed = spec.seed * 100003 + i
        try:
            rig.reset(traj_seed)
        except CoilerError:
            return {}, stats
        motion = LockstepMotion(self.robots.arms, self.motion_cfg)
        motion.reset(rig.joint_states())
        if sensor is not None:
            sensor.reset()
        poses0 = motion.tcp_poses(rig.joint_states())
        start_rot = Rotation.from_quat([p.quaternion_xyzw for p in poses0]).as_matrix()
        process = DualTwistProcess(spec.fiber.length_m, DualLimits(), rng, start_rot)
        kp, kp_true, conf, lost, ctrl, grip = [], [], [], [], [], []
        ok = True
        for t in range(spec.n_ticks + 1):
            truth = rig.truth()
            x_true = np.asarray(truth.keypoints_m, float)[:, :3].copy()
            poses = motion.tcp_poses(rig.joint_states())
            pos = np.stack([np.asarray(p.position_m, float) for p in poses])
            if sensor is not None:
                obs = sensor.step(rig.capture_views(), pos.copy())
                kp.append(np.asarray(obs.positions_m, float)[:, :3].copy())
                conf.append(np.asarray(obs.confidence, float).copy())
                lost.append(obs.status.value == "lost" or not np.all(np.isfinite(kp[-1])))
                if lost[-1]:
                    kp[-1] = np.zeros_like(kp[-1])  # never stored: a lost tick splits the recording
            else:
                kp.append(x_true + rng.normal(0.0, spec.noise_m, x_true.shape))
                conf.append(np.ones(N))
                lost.append(False)
            kp_true.append(x_true)
            grip.append(np.stack([np.concatenate([p.position_m, p.quaternion_xyzw]) for p in poses]))
            if t == spec.n_ticks:
                ctrl.append(np.zeros(12))
                break
            rot = Rotation.from_quat([p.quaternion_xyzw for p in poses]).as_matrix()
            cmd = process.step(pos, rot)
            ctrl.append(cmd)
            tick = stream_twist(rig, motion, cmd, servo_steps, servo_dt, stop_on_fault=True, send=rig.command_arms)
            if tick.faulted or rig.slipped_arms():
                ok = False
                ctrl[-1] = np.zeros(12)
                break
        trajs = split_recording(i, kp, kp_true, ctrl, conf, np.asarray(grip), lost, ok, spec.min_ticks,
                                {"seed": traj_seed}, drawn_fiber_params(rig), stats)
        return trajs, stats


def _warm_calibration(fiber: FiberConfig) -> None:
    """Calibrate the cell's cameras once in this process (cached), so parallel workers only read the cache."""
    from sim_rig.dual import DualArmRig

    rig = DualArmRig.from_names(fiber=fiber)
    try:
        make_dual_sensor(rig)
    finally:
        rig.close()


def collect_dual(fiber: FiberConfig, n_trajectories: int, n_ticks: int, seed: int, noise_m: float = 5e-4,
                 randomize: bool = True, command: str = "", progress: bool = True, perception: str = "camera",
                 min_ticks: int = 10, workers: int = 1):
    """Run the two-arm rig; returns (DatasetMeta, {name: Trajectory}) in the dataset format (d = 3, n_u = 12).

    perception: "camera" (both views + the calibrated two-view sensor) or "noise" (truth + N(0, noise_m²)).
    workers > 1: trajectories recorded in that many local processes (one rig each); each trajectory depends only on
    (seed, index), so the dataset is the same whatever the number of workers.
    """
    if perception not in ("camera", "noise"):
        raise CoilerError(f"collect dual: perception must be 'camera' or 'noise', got '{perception}'")
    spec = _Spec(fiber, n_ticks, seed, noise_m, randomize, perception, min_ticks)
    warm = (lambda: _warm_calibration(fiber)) if perception == "camera" else None
    trajs, stats = gather_trajectories(_Collector, spec, n_trajectories, workers, "collect dual", progress,
                                       before_parallel=warm)
    if not trajs:
        raise CoilerError("collect dual: no usable trajectory (every reset or motion failed)")
    if perception == "camera":
        how = (f"perception.multiview.MultiViewMarkerSensor on the two-arm cell's rendered cameras (calibrated in the rig); "
               f"{stats['lost_ticks']} lost ticks cut out, {stats['hidden_markers']} hidden-marker fill-ins (confidence 0), "
               f"{stats['cut_short']} trajectories cut short")
    else:
        how = f"rig truth + N(0, {noise_m} m) per coordinate (cameras not rendered); {stats['cut_short']} trajectories cut short"
    N = fiber.n_markers
    meta = DatasetMeta(N=N, d=3, n_u=12, dt_s=0.1, fixed_nodes=(), control_layout=dual_control_layout(N),
                       control_names=tuple(DUAL_TWIST), control_frame="table", fiber=dict(fiber.model_dump(mode="json")),
                       seed=seed, command=command, source="sim_rig_dual", perception=how,
                       gravity_m_s2=(0.0, 0.0, -G_M_S2))
    return meta, trajs


def coverage_statistics(ds) -> dict:
    """What a two-arm dataset covers (from its recorded tool poses and commands, all splits): gripper-to-gripper distance
    as a fraction of the fiber length, each tool's rotation from its trajectory's first pose, and the correlation of the
    two arms' commands per twist component — the figures `DualLimits` is checked by against the tuning tasks."""
    L = float(ds.meta.fiber["length_m"])
    dist, rot, u = [], [], []
    for tr in ds.trajectories.values():
        pose = np.asarray(tr.gripper_pose, float)  # (T, 2, 7)
        dist.append(np.linalg.norm(pose[:, 1, :3] - pose[:, 0, :3], axis=-1) / L)
        for a in range(2):
            q = Rotation.from_quat(pose[:, a, 3:7])
            rot.append((q * q[0].inv()).magnitude())
        u.append(np.asarray(tr.controls, float)[:-1])
    dist, rot, u = np.concatenate(dist), np.concatenate(rot), np.concatenate(u)
    pct = (1, 5, 50, 95, 99)
    return {"samples": int(dist.size),
            "gripper_distance_fraction_percentiles": dict(zip(map(str, pct), np.round(np.percentile(dist, pct), 3).tolist())),
            "gripper_distance_fraction_min": round(float(dist.min()), 3),
            "share_below_0p25_length": round(float((dist < 0.25).mean()), 4),
            "tool_rotation_rad_percentiles": dict(zip(map(str, pct), np.round(np.percentile(rot, pct), 3).tolist())),
            "tool_rotation_rad_max": round(float(rot.max()), 3),
            "share_rotation_above_0p6_rad": round(float((rot > 0.6).mean()), 4),
            "arm_command_correlation": [round(float(np.corrcoef(u[:, j], u[:, 6 + j])[0, 1]), 3) for j in range(6)]}
