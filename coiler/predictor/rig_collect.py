"""Training data from the PyBullet rig: random gripper twists through the same motion generator as the loop.

Per trajectory (seed_i = seed·100003 + i): the rig resets with randomised fiber parameters (friction,
stiffness, damping, marker jitter from the fiber's ranges) and a random initial arc (curvature drawn in
[curvature_min, curvature_max] 1/m, leaving the clip along +x into the working half-plane y >= 0); then at
10 Hz the random twist of `coiler.predictor.synthetic.TwistProcess` (smooth AR(1) noise + pull toward random
goal poses + holds, speed limits) passes its workspace guard — gripper-to-clip distance within
[0.35, 0.88]·L (never overstretched), y >= 0.03 m, yaw within ±1.8 rad of the clip→gripper direction — and is fed to
`controllers.motion.TwistMotion` at the robot's servo rate, the rig advancing one servo period per command.

Recorded per tick t (before applying u(t)): the true marker positions (x, y) from `Truth`, the perceived
ones = truth + N(0, noise_m²) (the perception stack's ~0.3–0.5 mm error, see FACTS; the camera is not
rendered so collection stays fast), the commanded twist u(t), and the TCP pose. A trajectory is cut short
(kept if >= 10 ticks) when the rig refuses a command or the motion generator reports a fault; a draw whose
initial fiber end the UR5 cannot reach is skipped (so fewer samples than asked can result, e.g. 5 200 of
6 000 for the 1.0 m fiber). Measured cost: 60–160 ms per sample on the shared 2-core machine.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from coiler.errors import CoilerError
from coiler.schemas import FiberConfig


def _quat_yaw(q: np.ndarray) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def collect_rig(fiber: FiberConfig, n_trajectories: int, n_ticks: int, seed: int, noise_m: float = 5e-4,
                randomize: bool = True, command: str = "", curvature_range: tuple[float, float] = (1.5, 5.0),
                progress: bool = True):
    """Run the rig; returns (DatasetMeta, {name: Trajectory}) in the dataset format (d = 2, n_u = 3)."""
    from controllers.config import MotionConfig
    from controllers.motion import TwistMotion
    from coiler.config import config_root, load
    from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, DatasetMeta, Trajectory
    from coiler.predictor.synthetic import MotionLimits, TwistProcess
    from sim_rig.rig import SimRig, load_rig_config
    from sim_rig.scene import arc_points

    base = load_rig_config(None)
    rig = SimRig.from_names(fiber=fiber, rig_config=base.model_copy(update={"randomize": randomize}))
    motion_cfg = load(MotionConfig, config_root() / "controllers" / "motion.yaml")
    servo_hz = rig.robot_config.servo_hz
    servo_steps = int(round(servo_hz * 0.1))
    servo_dt = 1.0 / servo_hz
    L = fiber.length_m
    lim = MotionLimits(yaw_dev_max_rad=1.8, y_min_m=0.03)
    rng = np.random.default_rng(seed)
    trajs: dict = {}
    t_start = time.perf_counter()
    stats = {"cut_short": 0, "ticks": 0}
    try:
        for i in range(n_trajectories):
            traj_seed = seed * 100003 + i
            kappa = float(rng.uniform(*curvature_range))
            try:
                rig.reset(traj_seed, layout_m=arc_points(L, kappa, n_points=200))
            except CoilerError:
                continue  # an unreachable initial end: skip this draw
            motion = TwistMotion(rig.robot_config, motion_cfg)
            motion.reset(rig.joint_state())
            kp, kp_true, ctrl, poses = [], [], [], []
            process = TwistProcess(1, L, lim, rng)
            ok = True
            for t in range(n_ticks + 1):
                truth = rig.truth()
                xy = np.asarray(truth.keypoints_m)[:, :2].copy()
                kp_true.append(xy)
                kp.append(xy + rng.normal(0.0, noise_m, xy.shape))
                pose = truth.gripper
                poses.append(np.concatenate([pose.position_m, pose.quaternion_xyzw]))
                if t == n_ticks:
                    ctrl.append(np.zeros(3))
                    break
                g = np.array([[pose.position_m[0], pose.position_m[1], _quat_yaw(pose.quaternion_xyzw)]])
                cmd = process.step(g)[0]
                ctrl.append(cmd)
                for _ in range(servo_steps):
                    jc = motion.step(cmd)
                    if motion.status.value in ("error", "stopped") or not rig.command(jc):
                        ok = False
                        break
                    rig.advance(servo_dt)
                if not ok:
                    ctrl[-1] = np.zeros(3)
                    break
            T = len(kp)
            if not ok:
                stats["cut_short"] += 1
                T = len(ctrl)  # the last tick's command did not complete: drop the state after it
            if T < 10:
                continue
            gp = np.asarray(poses[:T])[:, None, :]
            c = np.asarray(ctrl[:T])
            c[-1] = 0.0
            trajs[f"traj_{i:05d}"] = Trajectory(keypoints_m=np.asarray(kp[:T]), keypoints_true_m=np.asarray(kp_true[:T]),
                                                controls=c, gripper_pose=gp,
                                                fiber={"seed": traj_seed, "initial_curvature_1_m": kappa,
                                                       **{k: float(v) for k, v in rig.truth().extra.items() if k in ("friction", "stiffness_scale", "damping_scale")}})
            stats["ticks"] += T - 1
            if progress:
                el = time.perf_counter() - t_start
                print(f"collect rig: trajectory {i + 1}/{n_trajectories}, {stats['ticks']} samples, {el:.0f} s "
                      f"({1e3 * el / max(stats['ticks'], 1):.1f} ms/sample)", file=sys.stderr)
    finally:
        rig.close()
    if not trajs:
        raise CoilerError("collect rig: no usable trajectory (every reset or motion failed)")
    N = fiber.n_markers
    fiber_meta = dict(fiber.model_dump(mode="json"))
    meta = DatasetMeta(N=N, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,),
                       control_layout=({"node": N - 1, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                       control_names=tuple(PLANAR_CONTROL_NAMES), control_frame="table", fiber=fiber_meta, seed=seed,
                       command=command, source="sim_rig",
                       perception=f"rig truth + N(0, {noise_m} m) per marker (camera not rendered)")
    return meta, trajs
