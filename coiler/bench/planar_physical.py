"""`coiler bench planar-physical`: the planar cell's physical predictors against the planar rig, one tick at a time.

Records K trajectories of T ticks on the planar rig (`coiler.predictor.rig_collect`: random smooth twists through the
loop's motion generator, random initial arcs; perception = the rig's true keypoints, optionally + Gaussian noise, so
the figure is the model's error, not the camera's), with the fiber nominal (``--randomize``: drawn per seed, as the
Table 2 trials do). Each recorded tick t then gives each predictor the keypoints of ticks t−1, t, the tool yaw from the
recorded TCP pose and the commanded twist u(t); its error is that of the predicted marker displacement over the tick
against the recorded one (mean over the 11 inner markers and all ticks, mm), beside two references: predicting no
motion, and the gripper's displacement fading linearly to zero at the clip (a kinematic guess). Also per predictor the
wall time of one ``jacobian`` call (median, ms; on a loaded machine these are loaded figures).

Predictors: ``rod_physical`` (the fast planar rod: the same rod one tick from rest, configs/controllers/rod_physical.yaml), the one-tick modes of
``pure_physical``'s rod (`controllers.planar_physical.PlanarPhysicalPredictor`: quasi-static, dynamic, dynamic +
history) and ``pure_physical_shipped``, the predictor as configs/controllers/pure_physical.yaml sets it (its velocity
is the mean rate of a rollout that may be longer than the tick, so its one-tick error is not what it is chosen for).
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from coiler.core.checks import float_range, int_range
from coiler.core.config import config_root, load, load_named
from coiler.core.schemas import FiberConfig
from coiler.predictor.rig_collect import collect_rig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber file name (configs/fibers)")
    parser.add_argument("--trajectories", type=int_range(1, 1000), default=3, help="recorded trajectories (>= 1)")
    parser.add_argument("--ticks", type=int_range(2, 10000), default=40, help="ticks per trajectory (>= 2)")
    parser.add_argument("--seed", type=int_range(0, 2**31 - 1), default=0, help="seed of the recording")
    parser.add_argument("--randomize", action="store_true", help="draw the rig fiber's material per trajectory")
    parser.add_argument("--keypoint-noise-mm", type=float_range(0.0, 20.0), default=0.0,
                        help="Gaussian noise (mm, per coordinate) on the keypoints fed to the predictors")
    parser.add_argument("--sub", type=int_range(1, 6), default=2, help="pure_physical: rod nodes per marker interval")
    parser.add_argument("--substeps", type=int_range(1, 100), default=6, help="pure_physical: substeps per tick")


def predictors(fiber, sub: int, substeps: int) -> dict:
    """The compared predictors by name; each takes (history (2, N, 2), control (3,), yaw) → velocities (N, 2)."""
    from controllers.planar_physical import PlanarPhysicalPredictor

    rod = _shipped(fiber, "rod_physical")
    qs = PlanarPhysicalPredictor(fiber, sub=sub, substeps=substeps)
    dyn = PlanarPhysicalPredictor(fiber, sub=sub, substeps=substeps, dynamic=True)
    hist = PlanarPhysicalPredictor(fiber, sub=sub, substeps=substeps, dynamic=True, velocity_from_history=True)
    shipped = _shipped(fiber)
    return {
        "pure_physical_shipped": (shipped, lambda h, u, yaw: shipped.jacobian(h, u, gripper_yaw_rad=yaw)),
        "rod_physical": (rod, lambda h, u, yaw: rod.jacobian(h, u, gripper_yaw_rad=yaw)),
        "pure_physical_quasi_static": (qs, lambda h, u, yaw: qs.jacobian(h, u, gripper_yaw_rad=yaw)),
        "pure_physical_dynamic": (dyn, lambda h, u, yaw: dyn.jacobian(h, u, gripper_yaw_rad=yaw)),
        "pure_physical_dynamic_history": (hist, lambda h, u, yaw: hist.jacobian(h, u, gripper_yaw_rad=yaw)),
    }


def _shipped(fiber, name: str = "pure_physical"):
    """The predictor as configs/controllers/<name>.yaml sets it (pure_physical's rollout may span more than the tick)."""
    from controllers.planar_physical import PlanarPhysicalConfig

    return load(PlanarPhysicalConfig, config_root() / "controllers" / f"{name}.yaml").build(fiber, 0.1)


def compare(trajectories: dict, fiber, noise_m: float, seed: int, sub: int, substeps: int) -> dict:
    """Errors (mm) and Jacobian times (ms) of every predictor over the recorded ticks."""
    rng = np.random.default_rng(seed + 1)
    preds = predictors(fiber, sub, substeps)
    errs: dict[str, list] = {k: [] for k in preds}
    times: dict[str, list] = {k: [] for k in preds}
    zero, lin = [], []
    for tr in trajectories.values():
        kp = np.asarray(tr.keypoints_true_m, float)
        seen = kp + noise_m * rng.normal(size=kp.shape)
        quat = np.asarray(tr.gripper_pose)[:, 0, 3:7]
        yaws = 2.0 * np.arctan2(quat[:, 2], quat[:, 3])
        for t in range(1, len(kp) - 1):
            true_d = kp[t + 1] - kp[t]
            u = np.asarray(tr.controls[t], float)
            h = seen[t - 1:t + 1]
            for name, (pred, fn) in preds.items():
                t0 = time.perf_counter()
                f0, _ = fn(h, u, float(yaws[t]))
                times[name].append(time.perf_counter() - t0)
                errs[name].append(np.linalg.norm(f0 * pred.dt_s - true_d, axis=1)[1:-1])
            s = np.linspace(0.0, 1.0, len(true_d))[:, None]
            zero.append(np.linalg.norm(true_d, axis=1)[1:-1])
            lin.append(np.linalg.norm(s * true_d[-1] - true_d, axis=1)[1:-1])
    out = {}
    for name in preds:
        e = 1e3 * np.concatenate(errs[name])
        out[f"{name}_error_mm_mean"] = round(float(e.mean()), 3)
        out[f"{name}_error_mm_p95"] = round(float(np.percentile(e, 95)), 3)
        out[f"{name}_jacobian_ms_median"] = round(1e3 * float(np.median(times[name])), 2)
    out["zero_motion_error_mm_mean"] = round(float(1e3 * np.concatenate(zero).mean()), 3)
    out["linear_fade_error_mm_mean"] = round(float(1e3 * np.concatenate(lin).mean()), 3)
    out["ticks_compared"] = len(zero)
    return out


def run(args: argparse.Namespace) -> dict:
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    _, trajs = collect_rig(fiber, args.trajectories, args.ticks, args.seed, noise_m=0.0, randomize=args.randomize,
                           progress=False, perception="noise")
    out = compare(trajs, fiber, 1e-3 * args.keypoint_noise_mm, args.seed, args.sub, args.substeps)
    out.update(fiber=args.fiber, trajectories=len(trajs), ticks=args.ticks, seed=args.seed, randomize=bool(args.randomize),
               keypoint_noise_mm=args.keypoint_noise_mm, sub=args.sub, substeps=args.substeps,
               load_average_1min=round(os.getloadavg()[0], 2), cpu_count=os.cpu_count())
    return {k: (round(v, 6) if isinstance(v, float) and math.isfinite(v) else v) for k, v in out.items()}
