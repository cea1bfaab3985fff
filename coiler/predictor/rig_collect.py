"""Training data from the PyBullet rig: random gripper twists through the same motion generator as the loop.

Per trajectory (seed_i = seed·100003 + i): the rig resets with randomised fiber parameters (friction,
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

import math
import sys
import time
from pathlib import Path

import numpy as np

from coiler.core.errors import CoilerError
from coiler.core.schemas import FiberConfig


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


def collect_rig(fiber: FiberConfig, n_trajectories: int, n_ticks: int, seed: int, noise_m: float = 5e-4,
                randomize: bool = True, command: str = "", curvature_range: tuple[float, float] = (1.5, 5.0),
                progress: bool = True, perception: str = "camera", calibration_path: Path | None = None,
                runs_root: Path = Path("runs"), min_ticks: int = 10):
    """Run the rig; returns (DatasetMeta, {name: Trajectory}) in the dataset format (d = 2, n_u = 3).

    perception: "camera" (render + `MarkerSensor`) or "noise" (truth + N(0, noise_m²)); calibration_path: a camera
    calibration file for "camera" (default: calibrate once and cache it under ``runs_root/calibration``).
    """
    from controllers.config import MotionConfig
    from coiler.core.ur5 import UR5Kinematics
    from controllers.motion import TwistMotion
    from coiler.core.config import config_root, load
    from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, DatasetMeta, Trajectory
    from coiler.predictor.synthetic import MotionLimits, TwistProcess
    from coiler.servo import stream_twist
    from sim_rig.rig import SimRig, load_rig_config
    from sim_rig.scene import arc_points

    if perception not in ("camera", "noise"):
        raise CoilerError(f"collect rig: perception must be 'camera' or 'noise', got '{perception}'")
    base = load_rig_config(None)
    rig = SimRig.from_names(fiber=fiber, rig_config=base.model_copy(update={"randomize": randomize}))
    motion_cfg = load(MotionConfig, config_root() / "controllers" / "motion.yaml")
    kin = UR5Kinematics(rig.robot_config)
    servo_hz = rig.robot_config.servo_hz
    servo_steps = int(round(servo_hz * 0.1))
    servo_dt = 1.0 / servo_hz
    L = fiber.length_m
    N = fiber.n_markers
    lim = MotionLimits(yaw_dev_max_rad=1.8, y_min_m=0.03)
    rng = np.random.default_rng(seed)
    trajs: dict = {}
    t_start = time.perf_counter()
    stats = {"cut_short": 0, "ticks": 0, "lost_ticks": 0, "hidden_markers": 0}
    try:
        sensor = None
        if perception == "camera":
            from coiler.rig_calibration import ensure_calibration
            from perception.sensor import MarkerSensor

            calib = calibration_path or ensure_calibration(rig, runs_root)
            sensor = MarkerSensor.from_files(calib, fiber, np.asarray(base.clip_position_m, float), camera=rig.camera_config,
                                             clip_heading_rad=base.clip_yaw_rad)
        for i in range(n_trajectories):
            traj_seed = seed * 100003 + i
            kappa = float(rng.uniform(*curvature_range))
            try:
                rig.reset(traj_seed, layout_m=arc_points(L, kappa, n_points=200))
            except CoilerError:
                continue  # an unreachable initial end: skip this draw
            motion = TwistMotion(rig.robot_config, motion_cfg)
            motion.reset(rig.joint_state())
            if sensor is not None:
                sensor.reset()
            kp, kp_true, conf, lost, ctrl, poses = [], [], [], [], [], []
            process = TwistProcess(1, L, lim, rng)
            ok = True
            for t in range(n_ticks + 1):
                truth = rig.truth()
                xy_true = np.asarray(truth.keypoints_m)[:, :2].copy()
                T_tcp = kin.tcp_pose(rig.joint_state().positions_rad)
                yaw = math.atan2(T_tcp[1, 0], T_tcp[0, 0])
                if sensor is not None:
                    obs = sensor.step(rig.capture(), T_tcp[:2, 3].copy())
                    kp.append(np.asarray(obs.positions_m, float)[:, :2].copy())
                    conf.append(np.asarray(obs.confidence, float).copy())
                    lost.append(obs.status.value == "lost" or not np.all(np.isfinite(kp[-1])))
                    if lost[-1]:
                        kp[-1] = np.zeros_like(kp[-1])  # never stored: a lost tick splits the recording
                else:
                    kp.append(xy_true + rng.normal(0.0, noise_m, xy_true.shape))
                    conf.append(np.ones(N))
                    lost.append(False)
                kp_true.append(xy_true)
                poses.append(np.concatenate([T_tcp[:3, 3], _yaw_quat(yaw)]))
                if t == n_ticks:
                    ctrl.append(np.zeros(3))
                    break
                cmd = process.step(np.array([[T_tcp[0, 3], T_tcp[1, 3], yaw]]))[0]
                ctrl.append(cmd)
                if stream_twist(rig, motion, cmd, servo_steps, servo_dt, stop_on_fault=True).faulted:
                    ok = False
                    ctrl[-1] = np.zeros(3)
                    break
            T = len(kp)
            if not ok:
                stats["cut_short"] += 1
                T = len(ctrl)  # the last tick's command did not complete: drop the state after it
            stats["lost_ticks"] += int(sum(lost[:T]))
            params = {k: float(v) for k, v in rig.truth().extra.items() if k in ("friction", "stiffness_scale", "damping_scale")}
            for k, (a, b) in enumerate(_segments(lost[:T], min_ticks)):
                c = np.asarray(ctrl[a:b])
                c[-1] = 0.0  # the command after the last kept state is not part of this trajectory
                cf = np.asarray(conf[a:b])
                stats["hidden_markers"] += int((cf[:-1] <= 0.0).sum())
                name = f"traj_{i:05d}" if k == 0 else f"traj_{i:05d}_{k}"
                trajs[name] = Trajectory(keypoints_m=np.asarray(kp[a:b]), keypoints_true_m=np.asarray(kp_true[a:b]),
                                         controls=c, gripper_pose=np.asarray(poses[a:b])[:, None, :],
                                         keypoint_confidence=cf, rollout=f"traj_{i:05d}",
                                         fiber={"seed": traj_seed, "initial_curvature_1_m": kappa, "first_tick": a, **params})
                stats["ticks"] += b - a - 1
            if progress:
                el = time.perf_counter() - t_start
                print(f"collect rig: trajectory {i + 1}/{n_trajectories}, {stats['ticks']} samples, {el:.0f} s "
                      f"({1e3 * el / max(stats['ticks'], 1):.1f} ms/sample), lost ticks {stats['lost_ticks']}", file=sys.stderr)
    finally:
        rig.close()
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


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
