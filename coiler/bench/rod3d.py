"""`coiler bench rod3d`: latency of the two-arm cell's physical predictor (`controllers.rod3d.Rod3DPredictor`).

Times ``predict`` (2 rollouts: zero twist and the twist) and ``jacobian`` (14 rollouts in one batch: zero, the twist
and 12 forward differences) on the fiber hanging between the two-arm cell's reset grip points (the catenary of
configs/rig_dual.yaml with 1 mm of seeded jitter on the inner keypoints), a mixed 12-D twist, one intra-op thread
(as `coiler bench predictor`). Wall-clock medians / p95 and the CPU-time median (``*_cpu_ms_median``: the process's
own CPU time, less sensitive to other processes on a loaded machine); the 1-minute load average is reported beside
them (timings under load are not idle-machine figures). ``--rig-ticks K`` also measures the prediction against the two-arm rig: K ticks
of random 12-D twists (seeded), the predictor fed the rig's true keypoints and TCP poses (perfect perception), the
error of the predicted marker displacement over the tick against the true one, beside the error of predicting no
motion (`coiler.bench.rod3d_rig`).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from coiler.core.checks import float_range, int_range
from coiler.core.config import load_named
from coiler.core.errors import CoilerError
from coiler.core.schemas import FiberConfig
from coiler.core.types import Pose


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber file name (configs/fibers), nominal material")
    parser.add_argument("--iterations", type=int_range(1, 100000), default=100, help="timed calls per method (>= 1)")
    parser.add_argument("--warmup", type=int_range(0, 100000), default=5, help="untimed calls first (>= 0)")
    parser.add_argument("--sub", type=int_range(1, 6), default=2, help="rod nodes per marker interval, [1, 6]")
    parser.add_argument("--substeps", type=int_range(1, 100), default=6, help="substeps per 0.1 s tick, [1, 100]")
    parser.add_argument("--dynamic", action="store_true", help="the rod with inertia (from rest) instead of quasi-static")
    parser.add_argument("--velocity-from-history", action="store_true",
                        help="with --dynamic: the rod starts with the keypoints' velocity over the last tick (m = 1)")
    parser.add_argument("--rig-ticks", type=int_range(0, 10000), default=0, help="also compare with the rig over K ticks")
    parser.add_argument("--seed", type=int_range(0, 2**31 - 1), default=0, help="seed of the jitter and the rig's twists")
    parser.add_argument("--twist-correlation", type=float_range(0.0, 0.99), default=0.0,
                        help="AR(1) correlation of the rig comparison's twists from tick to tick, [0, 0.99] (0: white)")
    parser.add_argument("--keypoint-noise-mm", type=float_range(0.0, 20.0), default=0.0,
                        help="Gaussian noise (mm, per coordinate) on the keypoints fed to the predictor in the rig comparison")
    parser.add_argument("--rig-settle-ticks", type=int_range(0, 100), default=0,
                        help="rig comparison: hold the tools still this many ticks after each predicted tick (0: none)")
    parser.add_argument("--twist-scale", type=float_range(0.0, 10.0), default=1.0,
                        help="scale of the rig comparison's random twists (1: 3 cm/s, 0.3 rad/s per axis, std)")


def hanging_keypoints(n: int, length_m: float, jitter_m: float, seed: int):
    """Keypoints (n, 3) of the fiber hanging between the two-arm cell's reset grip points and both TCP poses."""
    from scipy.spatial.transform import Rotation

    from sim_rig.dual import catenary_points
    from sim_rig.dual_config import load_dual_rig_config

    cfg = load_dual_rig_config()
    cx, cy = cfg.span_center_m
    h = 0.5 * cfg.span_m
    start, end = np.array([cx - h, cy, cfg.hold_height_m]), np.array([cx + h, cy, cfg.hold_height_m])
    curve = catenary_points(start, end, length_m, 6000)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))]
    sn = np.linspace(0.0, s[-1], n)
    kp = np.stack([np.interp(sn, s, curve[:, i]) for i in range(3)], 1)
    kp[1:-1] += jitter_m * np.random.default_rng(seed).normal(size=(n - 2, 3))
    q0 = Rotation.from_euler("zy", [180, 180], degrees=True).as_quat()
    q1 = Rotation.from_euler("y", 180, degrees=True).as_quat()
    return kp, (Pose(kp[0].copy(), q0), Pose(kp[-1].copy(), q1))


def _stats(ts: list[float]) -> tuple[float, float]:
    ts = sorted(ts)
    return ts[len(ts) // 2] * 1e3, ts[int(0.95 * (len(ts) - 1))] * 1e3


def run(args: argparse.Namespace) -> dict:
    import torch

    from controllers.rod3d import Rod3DPredictor

    torch.set_num_threads(1)
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    if args.velocity_from_history and not args.dynamic:
        raise CoilerError("bench rod3d: --velocity-from-history needs --dynamic")
    pred = Rod3DPredictor(fiber, sub=args.sub, substeps=args.substeps, dynamic=args.dynamic,
                          velocity_from_history=args.velocity_from_history)
    kp, poses = hanging_keypoints(fiber.n_markers, fiber.length_m, 1e-3, args.seed)
    pred.set_grippers(poses)
    history = np.stack([kp - 1e-3 * np.ones(3), kp])[-(pred.m + 1):]
    u = np.array([0.01, -0.005, 0.003, 0.05, 0.0, 0.1, -0.01, 0.0, 0.005, 0.0, -0.05, 0.0])
    out: dict = {}
    for name, fn in (("predict", lambda: pred.predict(history, u)), ("jacobian", lambda: pred.jacobian(history, u))):
        for _ in range(args.warmup):
            fn()
        ts, cpu = [], []
        for _ in range(args.iterations):
            t, c = time.perf_counter(), time.process_time()
            fn()
            ts.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        med, p95 = _stats(ts)
        out[f"{name}_ms_median"] = round(med, 3)
        out[f"{name}_ms_p95"] = round(p95, 3)
        out[f"{name}_cpu_ms_median"] = round(_stats(cpu)[0], 3)
    if args.rig_ticks:
        from coiler.bench.rod3d_rig import compare_with_rig

        out.update(compare_with_rig(pred, fiber, args.rig_ticks, args.seed, args.twist_scale, args.twist_correlation,
                                    1e-3 * args.keypoint_noise_mm, args.rig_settle_ticks))
    out.update(fiber=args.fiber, sub=args.sub, substeps=args.substeps, dynamic=bool(args.dynamic), velocity_from_history=bool(args.velocity_from_history), m=pred.m,
               rod_nodes=(fiber.n_markers - 1) * args.sub + 1, threads=torch.get_num_threads(),
               iterations=args.iterations, load_average_1min=round(os.getloadavg()[0], 2), cpu_count=os.cpu_count())
    return out
