"""Training data from the PyBullet rig: random gripper twists through the same motion generator as the loop.

Per trajectory i (rig seed seed·100003 + i; random stream from (seed, i) alone, so trajectories are independent of each
other and of how `coiler collect --workers N` shares them out): the rig resets with randomised fiber parameters (friction,
stiffness, damping, marker jitter from the fiber's ranges) and a random initial arc (curvature drawn in
[curvature_min, curvature_max] 1/m, leaving the clip along +x into the working half-plane y >= 0); then at
10 Hz the random twist of `coiler.predictor.synthetic.TwistProcess` (smooth AR(1) noise + pull toward random
goal poses + holds, speed limits) passes its workspace guard — gripper-to-clip distance within
[0.35, 0.88]·L (never overstretched), y >= 0.03 m, yaw within ±1.8 rad of the clip→gripper direction — and is fed to
`controllers.motion.TwistMotion` at the robot's servo rate, the rig advancing one servo period per command.

Recorded per tick t (before applying u(t)): the true marker positions (x, y) from `Truth` (evaluation only),
the perceived ones, the commanded twist u(t), and the TCP pose from the joint state + forward kinematics
(what a real cell records). Perceived keypoints (``perception``):
- ``"camera"`` (default): the rig's overhead camera is rendered and the shipped `perception.MarkerSensor`
  (calibrated from ChArUco images, as in `coiler run`) turns each frame into keypoints, exactly as in the
  loop, anchored at the kinematic gripper position; per-marker confidences are stored
  (``keypoint_confidence``, 0 = hidden marker whose position is the tracker's fill-in). A tick whose status is
  ``lost`` cuts the recording: the pieces before and after become separate trajectories of the same
  ``rollout`` (so they land in the same split), each kept if it has >= 10 ticks.
- ``"noise"``: truth + N(0, noise_m²) per coordinate (no rendering: ~20 ms per sample faster).
A trajectory is cut short (kept if >= 10 ticks) when the rig refuses a command or the motion generator
reports a fault; a draw whose initial fiber end the UR5 cannot reach is skipped (so fewer samples than asked
can result, e.g. 5 200 of 6 000 for the 1.0 m fiber). Measured cost: 60–160 ms per sample on the shared 2-core
machine without the camera.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coiler.core.config import config_root, load
from coiler.core.errors import CoilerError
from coiler.core.geometry import yaw_of, yaw_quat
from coiler.core.schemas import FiberConfig
from coiler.core.ur5 import UR5Kinematics
from coiler.parallel import Runner
from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, DatasetMeta, Trajectory
from coiler.predictor.synthetic import MotionLimits, TwistProcess
from coiler.rig_calibration import ensure_calibration
from coiler.servo import stream_twist
from controllers.config import MotionConfig
from controllers.motion import TwistMotion


def _segments(lost: list[bool], min_len: int) -> list[tuple[int, int]]:
    """[start, stop) index ranges of the runs of ticks that are not lost, each at least ``min_len`` long."""
    out, start = [], None
    for t, bad in enumerate(lost + [True]):
        if not bad and start is None:
            start = t
        elif bad and start is not None:
            if t - start >= min_len:
                out.append((start, t))
            start = None
    return out


@dataclass(frozen=True)
class _Spec:
    """What a collection worker needs (picklable): everything but the trajectory indices."""

    fiber: FiberConfig
    n_ticks: int
    seed: int
    noise_m: float
    randomize: bool
    curvature_range: tuple[float, float]
    perception: str
    calibration_path: Path | None
    min_ticks: int


def drawn_fiber_params(rig) -> dict:
    """The fiber values a seeded rig reset drew (friction, stiffness and damping scales), from its truth extras."""
    return {k: float(v) for k, v in rig.truth().extra.items() if k in ("friction", "stiffness_scale", "damping_scale")}


def split_recording(i: int, kp: list, kp_true: list, ctrl: list, conf: list, gripper_pose: np.ndarray, lost: list[bool],
                    completed: bool, min_ticks: int, fiber_attrs: dict, drawn: dict, stats: dict) -> dict:
    """Recording i (per tick: perceived and true keypoints, the command, confidences, the tools' poses (T, G, 7), lost
    flags) as dataset trajectories: cut at lost ticks into parts of at least ``min_ticks``, each part's last command
    zeroed (it belongs to no kept transition); a recording cut short by a fault (``completed`` False) drops the state
    after its last command. Each part's ``fiber`` attribute: ``fiber_attrs``, its first tick, then the ``drawn`` values.
    Adds to ``stats`` (cut_short, lost_ticks, hidden_markers, ticks)."""
    T = len(kp)
    if not completed:
        stats["cut_short"] += 1
        T = len(ctrl)  # the last tick's command did not complete: drop the state after it
    stats["lost_ticks"] += int(sum(lost[:T]))
    trajs = {}
    for k, (a, b) in enumerate(_segments(lost[:T], min_ticks)):
        c = np.asarray(ctrl[a:b])
        c[-1] = 0.0  # the command after the last kept state is not part of this trajectory
        cf = np.asarray(conf[a:b])
        stats["hidden_markers"] += int((cf[:-1] <= 0.0).sum())
        name = f"traj_{i:05d}" if k == 0 else f"traj_{i:05d}_{k}"
        trajs[name] = Trajectory(keypoints_m=np.asarray(kp[a:b]), keypoints_true_m=np.asarray(kp_true[a:b]),
                                 controls=c, gripper_pose=np.asarray(gripper_pose[a:b]), keypoint_confidence=cf,
                                 rollout=f"traj_{i:05d}", fiber={**fiber_attrs, "first_tick": a, **drawn})
        stats["ticks"] += b - a - 1
    return trajs


def _trajectory_rng(seed: int, i: int) -> np.random.Generator:
    """Trajectory i's random stream: a function of (seed, i) only, so a trajectory does not depend on the others."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(i)]))


class _Collector:
    """One rig (+ sensor) that records trajectories by index; `close` releases the rig."""

    def __init__(self, spec: _Spec) -> None:
        from sim_rig.rig import SimRig, load_rig_config

        self.spec = spec
        self.base = load_rig_config(None)
        self.rig = SimRig.from_names(fiber=spec.fiber, rig_config=self.base.model_copy(update={"randomize": spec.randomize}))
        try:
            self.motion_cfg = load(MotionConfig, config_root() / "controllers" / "motion.yaml")
            self.kin = UR5Kinematics(self.rig.robot_config)
            self.sensor = None
            if spec.perception == "camera":
                from perception.sensor import MarkerSensor

                calib = spec.calibration_path or ensure_calibration(self.rig)
                self.sensor = MarkerSensor.from_files(calib, spec.fiber, np.asarray(self.base.clip_position_m, float),
                                                      camera=self.rig.camera_config, clip_heading_rad=self.base.clip_yaw_rad)
        except BaseException:
            self.rig.close()
            raise

    def close(self) -> None:
        self.rig.close()

    def trajectory(self, i: int) -> tuple[dict, dict]:
        """Record trajectory i: ({name: Trajectory} (none if its draw was unreachable, several if lost ticks cut it), stats)."""
        from sim_rig.scene import arc_points

        spec, rig, kin, sensor = self.spec, self.rig, self.kin, self.sensor
        servo_hz = rig.robot_config.servo_hz
        servo_steps = int(round(servo_hz * 0.1))
        servo_dt = 1.0 / servo_hz
        L, N = spec.fiber.length_m, spec.fiber.n_markers
        lim = MotionLimits(yaw_dev_max_rad=1.8, y_min_m=0.03)
        rng = _trajectory_rng(spec.seed, i)
        stats = {"cut_short": 0, "ticks": 0, "lost_ticks": 0, "hidden_markers": 0}
        traj_seed = spec.seed * 100003 + i
        kappa = float(rng.uniform(*spec.curvature_range))
        try:
            rig.reset(traj_seed, layout_m=arc_points(L, kappa, n_points=200))
        except CoilerError:
            return {}, stats  # an unreachable initial end: skip this draw
        motion = TwistMotion(rig.robot_config, self.motion_cfg)
        motion.reset(rig.joint_state())
        if sensor is not None:
            sensor.reset()
        kp, kp_true, conf, lost, ctrl, poses = [], [], [], [], [], []
        process = TwistProcess(1, L, lim, rng)
        ok = True
        for t in range(spec.n_ticks + 1):
            truth = rig.truth()
            xy_true = np.asarray(truth.keypoints_m)[:, :2].copy()
            T_tcp = kin.tcp_pose(rig.joint_state().positions_rad)
            yaw = yaw_of(T_tcp)
            if sensor is not None:
                obs = sensor.step((rig.capture(),), T_tcp[None, :3, 3].copy())
                kp.append(np.asarray(obs.positions_m, float)[:, :2].copy())
                conf.append(np.asarray(obs.confidence, float).copy())
                lost.append(obs.status.value == "lost" or not np.all(np.isfinite(kp[-1])))
                if lost[-1]:
                    kp[-1] = np.zeros_like(kp[-1])  # never stored: a lost tick splits the recording
            else:
                kp.append(xy_true + rng.normal(0.0, spec.noise_m, xy_true.shape))
                conf.append(np.ones(N))
                lost.append(False)
            kp_true.append(xy_true)
            poses.append(np.concatenate([T_tcp[:3, 3], yaw_quat(yaw)]))
            if t == spec.n_ticks:
                ctrl.append(np.zeros(3))
                break
            cmd = process.step(np.array([[T_tcp[0, 3], T_tcp[1, 3], yaw]]))[0]
            ctrl.append(cmd)
            if stream_twist(rig, motion, cmd, servo_steps, servo_dt, stop_on_fault=True).faulted:
                ok = False
                ctrl[-1] = np.zeros(3)
                break
        trajs = split_recording(i, kp, kp_true, ctrl, conf, np.asarray(poses)[:, None, :], lost, ok, spec.min_ticks,
                                {"seed": traj_seed, "initial_curvature_1_m": kappa}, drawn_fiber_params(rig), stats)
        return trajs, stats


def _record_chunk(job: tuple[type, object, list[int]]) -> list[tuple[int, dict, dict]]:
    """A worker's share: one collector (one rig) records the listed trajectories; [(index, trajectories, stats)]."""
    collector_cls, spec, indices = job
    collector = collector_cls(spec)
    try:
        return [(i, *collector.trajectory(i)) for i in indices]
    finally:
        collector.close()


def gather_trajectories(collector_cls, spec, n_trajectories: int, workers: int, label: str, progress: bool,
                        before_parallel=None) -> tuple[dict, dict]:
    """Trajectories 0..n_trajectories-1 recorded by ``collector_cls(spec).trajectory(i)`` (a module-level class with
    ``close()``) in this process (workers <= 1) or in chunks on ``workers`` local processes (several chunks per worker, so the slow ones do
    not leave a core idle); returns (trajectories by name, summed stats) in index order, so the result is the same for
    any number of workers. ``before_parallel``: called once before the processes start (e.g. to warm a cache)."""
    parts: dict[int, tuple[dict, dict]] = {}
    t_start = time.perf_counter()

    def report(done: int) -> None:
        if progress:
            el = time.perf_counter() - t_start
            ticks = sum(st["ticks"] for _, st in parts.values())
            lost = sum(st["lost_ticks"] for _, st in parts.values())
            print(f"{label}: trajectory {done}/{n_trajectories}, {ticks} samples, {el:.0f} s "
                  f"({1e3 * el / max(ticks, 1):.1f} ms/sample), lost ticks {lost}", file=sys.stderr)

    if workers <= 1:
        collector = collector_cls(spec)
        try:
            for i in range(n_trajectories):
                parts[i] = collector.trajectory(i)
                report(len(parts))
        finally:
            collector.close()
    else:
        if before_parallel is not None:
            before_parallel()
        n_chunks = min(n_trajectories, 4 * workers)
        bounds = np.linspace(0, n_trajectories, n_chunks + 1).round().astype(int)
        jobs = [(collector_cls, spec, list(range(a, b))) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        with Runner(workers) as runner:
            for _, results in runner.run(_record_chunk, jobs):
                for i, trajs_i, stats_i in results:
                    parts[i] = (trajs_i, stats_i)
                report(len(parts))
    trajs: dict = {}
    stats = {"cut_short": 0, "ticks": 0, "lost_ticks": 0, "hidden_markers": 0}
    for i in sorted(parts):
        trajs.update(parts[i][0])
        for k in stats:
            stats[k] += parts[i][1].get(k, 0)
    return trajs, stats


def collect_rig(fiber: FiberConfig, n_trajectories: int, n_ticks: int, seed: int, noise_m: float = 5e-4,
                randomize: bool = True, command: str = "", curvature_range: tuple[float, float] = (1.5, 5.0),
                progress: bool = True, perception: str = "camera", calibration_path: Path | None = None,
                min_ticks: int = 10, workers: int = 1):
    """Run the rig; returns (DatasetMeta, {name: Trajectory}) in the dataset format (d = 2, n_u = 3).

    perception: "camera" (render + `MarkerSensor`) or "noise" (truth + N(0, noise_m²)); calibration_path: a camera
    calibration file for "camera" (default: calibrate once, cached in the user-level cache, see `coiler.cache`).
    workers > 1: trajectories are recorded in that many local processes (chunks of consecutive trajectories, one rig
    each); each trajectory depends only on (seed, index), so the dataset is the same whatever the number of workers.
    """
    if perception not in ("camera", "noise"):
        raise CoilerError(f"collect rig: perception must be 'camera' or 'noise', got '{perception}'")
    spec = _Spec(fiber, n_ticks, seed, noise_m, randomize, tuple(curvature_range), perception, calibration_path, min_ticks)
    N = fiber.n_markers
    trajs, stats = gather_trajectories(_Collector, spec, n_trajectories, workers, "collect rig", progress)
    if not trajs:
        raise CoilerError("collect rig: no usable trajectory (every reset or motion failed)")
    fiber_meta = dict(fiber.model_dump(mode="json"))
    if perception == "camera":
        how = (f"perception.MarkerSensor on the rig's rendered camera (calibrated from ChArUco images); {stats['lost_ticks']} "
               f"lost ticks cut out, {stats['hidden_markers']} hidden-marker fill-ins (confidence 0)")
    else:
        how = f"rig truth + N(0, {noise_m} m) per coordinate (camera not rendered)"
    meta = DatasetMeta(N=N, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,),
                       control_layout=({"node": N - 1, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                       control_names=tuple(PLANAR_CONTROL_NAMES), control_frame="table", fiber=fiber_meta, seed=seed,
                       command=command, source="sim_rig", perception=how)
    return meta, trajs


