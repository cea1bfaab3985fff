"""`coiler bench mpc`: MPC solve time on seeded random problems of the real size, and the motion generator's step time.

``--cell dual``: the two-arm MPC on QP problems recorded from two-arm trials, shipped solver beside the former one
(`coiler.qp_problems`); ``--record FILE`` records a new problem file first and benches on it.
The planar bench (default ``--cell planar``):

Problems: N = 13 keypoints in 2D, n_u = 3 (vx, vy, ωz), the shipped MPC config's horizon. Each problem is a fiber-like
layout (clip → gripper along a random bend), a target displaced by a smooth random bending mode (≤ ~6 cm), and a
Jacobian shaped like a dragged rod (keypoint i follows the gripper with weight s_i = arc fraction, the rotation moves
it ∝ s_i² about the gripper) plus noise; f0 = J·u_ref plus creep noise. Each problem runs `--ticks` closed-loop
ticks on that linear plant (with a 20 % Jacobian mismatch), so warm starts and matrix updates are exercised as in the
loop. Timing: wall time of `LinearizedMPC.solve` (build numbers + OSQP update + solve), and the thread's CPU time beside
it (on a shared 2-core machine the wall-time tail is mostly preemption). Motion: `TwistMotion.step` on
the shipped robot/motion configs with a twist that changes every 10 ms (IK recomputed) — the loop's pattern; and the
effective delay of a 0.04 m/s twist step (what the MPC's model, which applies u(k) at once, does not see).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from coiler import qp_problems
from coiler.core.checks import float_range, in_file, int_range, names, out_dir, out_file, seed
from coiler.core.config import config_root, load, load_named
from coiler.core.schemas import RobotConfig
from coiler.core.types import JointState
from controllers.config import MotionConfig, MPCConfig, load_mpc_config
from controllers.motion import TwistMotion
from controllers.mpc import LinearizedMPC

N_KEYPOINTS, DIM, N_U = 13, 2, 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=seed, default=0, help="seed of the random problems (default 0)")
    parser.add_argument("--problems", type=int_range(1, 100000), default=50, help="number of random problems (default 50)")
    parser.add_argument("--ticks", type=int_range(1, 100000), default=20, help="closed-loop ticks per problem (default 20)")
    parser.add_argument("--mpc-config", default="mpc", help="MPC config name in configs/controllers/ or a YAML path (default mpc)")
    parser.add_argument("--motion-steps", type=int_range(1, 10000000), default=5000, help="motion generator servo steps to time (default 5000)")
    parser.add_argument("--cell", choices=("planar", "dual"), default="planar",
                        help="planar: random one-arm problems (default); dual: the two-arm MPC on recorded problems, beside the former solver")
    parser.add_argument("--problems-file", type=in_file, default=None,
                        help="--cell dual: recorded problems (.npz; default: the shipped sample of the table1 tasks)")
    parser.add_argument("--repeat", type=int_range(1, 1000), default=3, help="--cell dual: replays of the problem set (default 3)")
    parser.add_argument("--record", type=out_file(".npz"), default=None,
                        help="--cell dual: record a problem file (.npz) from trials first, then bench on it")
    parser.add_argument("--record-tasks", type=names, default=["table1_a", "table1_b", "table1_c", "table1_d", "table1_e"],
                        help="--record: two-arm tasks (default the table1 tasks)")
    parser.add_argument("--record-controllers", type=names, default=["pignn", "pure_physical", "fkm"],
                        help="--record: controllers (default pignn,pure_physical,fkm)")
    parser.add_argument("--record-seconds", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=10.0,
                        help="--record: simulated seconds per trial (default 10)")
    parser.add_argument("--record-every", type=int_range(1, 10000), default=10, help="--record: keep every k-th tick (default 10)")
    parser.add_argument("--runs", type=out_dir, default=None, help="--record: folder for the trials' run folders (default: a temporary folder)")


def random_problem(rng: np.random.Generator, length_m: float = 0.6) -> dict:
    """One fiber-like problem: keypoints (N, 2), target (N, 2), Jacobian (2N, 3), clip (2,)."""
    s = np.linspace(0.0, 1.0, N_KEYPOINTS)
    clip = np.zeros(2)
    heading = np.pi / 2 + rng.uniform(-0.6, 0.6)
    curvature = rng.uniform(-2.0, 2.0)
    ang = heading + curvature * s * length_m
    seg = np.diff(s)[:, None] * length_m * 0.9 * np.column_stack([np.cos(ang[1:]), np.sin(ang[1:])])
    X = clip + np.vstack([np.zeros(2), np.cumsum(seg, axis=0)])
    modes = np.column_stack([np.sin(np.pi * s / 2), np.sin(np.pi * s), np.sin(1.5 * np.pi * s)])
    disp = modes @ rng.normal(0.0, 0.02, (3, 2))
    target = X + disp
    return {"X": X, "target": target, "clip": clip, "J": rod_jacobian(X, s, rng)}


def rod_jacobian(X: np.ndarray, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A dragged-rod-like keypoint Jacobian (2N, 3) at layout X, with 5 % noise."""
    p = X[-1]
    J = np.zeros((2 * N_KEYPOINTS, N_U))
    for i in range(N_KEYPOINTS):
        r = X[i] - p
        J[2 * i : 2 * i + 2, :2] = s[i] * np.eye(2)
        J[2 * i : 2 * i + 2, 2] = s[i] ** 2 * np.array([-r[1], r[0]])
    return J * (1.0 + rng.normal(0.0, 0.05, J.shape))


def bench_mpc(config: MPCConfig, seed: int, problems: int, ticks: int) -> dict:
    rng = np.random.default_rng(seed)
    mpc = LinearizedMPC(config, N_KEYPOINTS, DIM, N_U, fiber_length_m=0.6)
    times, cpu, iters, statuses, final_err = [], [], [], Counter(), []
    s = np.linspace(0.0, 1.0, N_KEYPOINTS)
    for _ in range(problems):
        prob = random_problem(rng)
        X, target, clip = prob["X"].copy(), prob["target"], prob["clip"]
        mpc.reset()
        u = np.zeros(N_U)
        yaw = float(np.arctan2(X[-1, 1] - clip[1], X[-1, 0] - clip[0]) + rng.uniform(-1.0, 1.0))
        for _ in range(ticks):
            J = rod_jacobian(X, s, rng)
            f0 = J @ u + rng.normal(0.0, 0.001, 2 * N_KEYPOINTS)
            c0 = time.thread_time()
            sol = mpc.solve(X, target, f0, J, u, u, clip_m=clip, gripper_yaw_rad=yaw)
            cpu.append(time.thread_time() - c0)
            times.append(sol.solve_time_s)
            iters.append(sol.iterations)
            statuses[sol.status.value] += 1
            J_true = J * (1.0 + rng.normal(0.0, 0.2, J.shape))
            X = X + config.dt_s * (J_true @ sol.twist).reshape(N_KEYPOINTS, DIM)
            u = sol.twist
            yaw += config.dt_s * u[2]
        final_err.append(float(np.mean(np.linalg.norm(X - target, axis=1))))
    ms = np.array(times) * 1e3
    return {
        "solve_ms_median": float(np.median(ms)),
        "solve_ms_p99": float(np.percentile(ms, 99)),
        "solve_ms_max": float(ms.max()),
        # CPU time of this thread: separates the solver's own cost from preemption on a shared machine.
        "solve_cpu_ms_median": float(np.median(cpu) * 1e3),
        "solve_cpu_ms_p99": float(np.percentile(cpu, 99) * 1e3),
        "iterations_median": float(np.median(iters)),
        "statuses": dict(statuses),
        "solves": len(times),
        "qp_variables": mpc.n_z,
        "qp_constraints": mpc.n_con,
        "horizon": config.horizon,
        "toy_final_shape_error_cm_mean": float(np.mean(final_err) * 100),
    }


def bench_motion(steps: int, seed: int) -> dict:
    robot = load(RobotConfig, config_root() / "robot.yaml")
    motion = TwistMotion(robot, load_named(MotionConfig, "controllers", "motion"))
    motion.reset(JointState(positions_rad=np.array(robot.home_rad), velocities_rad_s=np.zeros(6), timestamp_s=0.0))
    rng = np.random.default_rng(seed)
    per_twist = max(1, round(robot.servo_hz * 0.01))
    twist = np.zeros(3)
    times = np.empty(steps)
    cpu = np.empty(steps)
    for k in range(steps):
        if k % per_twist == 0:
            twist = np.clip(twist + rng.normal(0.0, 0.005, 3), [-0.05, -0.05, -0.3], [0.05, 0.05, 0.3])
        t0, c0 = time.perf_counter(), time.thread_time()
        motion.step(twist)
        times[k], cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
    us = times * 1e6
    return {"step_us_median": float(np.median(us)), "step_us_p99": float(np.percentile(us, 99)),
            "step_cpu_us_median": float(np.median(cpu) * 1e6), "step_cpu_us_p99": float(np.percentile(cpu, 99) * 1e6), "servo_hz": robot.servo_hz,
            "twist_step_lag_ms": twist_step_lag_s(robot, motion, 0.04) * 1e3}


def twist_step_lag_s(robot: RobotConfig, motion: TwistMotion, step_m_s: float) -> float:
    """Effective delay of the jerk-limited motion for a planar twist step from rest (the MPC's per-tick change at its
    acceleration bound): the TCP's position deficit after the ramp divided by the step speed."""
    q0 = np.array(robot.home_rad)
    motion.reset(JointState(positions_rad=q0, velocities_rad_s=np.zeros(6), timestamp_s=0.0))
    steps = int(robot.servo_hz * 0.6)
    for _ in range(steps):
        cmd = motion.step(np.array([step_m_s, 0.0, 0.0]))
    x0 = motion.kinematics.tcp_pose(q0)[0, 3]
    x1 = motion.kinematics.tcp_pose(cmd.positions_rad)[0, 3]
    return (step_m_s * steps / robot.servo_hz - (x1 - x0)) / step_m_s


def run_dual(args: argparse.Namespace) -> dict:
    """--cell dual: record (with --record) and bench the shipped two-arm MPC beside the former solver."""
    cfg = load_mpc_config("mpc_dual", realtime=False)  # no time cap: every solve runs to its end, so the two are comparable
    if args.record is not None:
        with tempfile.TemporaryDirectory() as tmp:
            problems = qp_problems.record_problems(args.record_tasks, args.record_controllers, args.seed, args.record_seconds,
                                                args.record_every, Path(args.runs or tmp))
        problems["reference_controls"] = qp_problems.replay(problems, [qp_problems.former_config(cfg)])[0]["controls"].astype(np.float32)
        problems.update(qp_problems.cost_weights(cfg))  # the weights the reference plans were computed with
        np.savez_compressed(args.record, **problems)
        path = args.record
    else:
        path = args.problems_file or qp_problems.SHIPPED_PROBLEMS
    out = qp_problems.bench_dual(cfg, qp_problems.load_problems(path), args.repeat)
    out["problems_file"] = str(path) if args.problems_file or args.record else "shipped"
    return out


def run(args: argparse.Namespace) -> dict:
    if args.cell == "dual":
        return run_dual(args)
    config = load_named(MPCConfig, "controllers", args.mpc_config)
    result = bench_mpc(config, args.seed, args.problems, args.ticks)
    result.update(bench_motion(args.motion_steps, args.seed))
    return result
