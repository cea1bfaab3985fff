"""MPC QP problems recorded from trials, and their replay through solver configurations (library of
`coiler bench mpc --cell dual` and the solver tests): today the two-arm MPC's, whose QP is the one worth recording.

A problem is one tick's two-arm `LinearizedMPC.solve` inputs (keypoints, target, f0, J, u_prev, gripper and tool poses, bases,
weights; the MPC's fiber length and workspace boxes), recorded with `record_problems` from closed-loop trials (a
`TrialOptions.wrap` hook; nothing else of the trial changes) and stored float32 in an .npz (`SHIPPED_PROBLEMS`:
the shipped sample of the Table 1 tasks, `--record` writes a new one). Stored with them: ``reference_controls``, the
plan (H, 12) the former solver (`former_config`: the condensed QP with the former OSQP settings) returns on the stored
numbers, replayed in order — what a new formulation or setting must reproduce to solver tolerance.

The bench replays every trial's problems in order (warm starts as in the loop) through the shipped solver and the
former one side by side, one problem after the other (so machine load hits both alike), `--repeat` times: wall time of
`solve` (numbers, OSQP update, solve) and the thread's CPU time beside it, ADMM iterations, statuses, and the largest
difference of the plans from each other and from ``reference_controls``.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from coiler.core.errors import ConfigError
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial
from controllers.config import MPCConfig
from controllers.layout import ANGULAR, LINEAR, ControlLayout
from controllers.mpc import LinearizedMPC

SHIPPED_PROBLEMS = Path(__file__).parent / "bench" / "dual_qp_problems.npz"
FORMER_OSQP = {"rho": 0.1, "adaptive_rho_interval": 25, "scaling": 10}  # the settings before the sums formulation
_INPUTS = ("keypoints", "target", "f0", "jacobian", "u_prev", "grippers", "tool_axes", "start_axes", "bases", "weights")
_PER_TRIAL = ("fiber_length_m", "workspace_min_m", "workspace_max_m")
#: the cost weights a problem file's ``reference_controls`` were computed with are stored beside them (``cost_<field>``);
#: the shipped file's are those of configs/controllers/mpc_dual.yaml when it was recorded (before the angular
#: re-weighting): the solvers are compared at the weights of the reference, whatever the shipped weights are now
COST_FIELDS = ("effort_weight", "rate_weight", "end_twist_weight")
SHIPPED_REFERENCE_WEIGHTS = {"effort_weight": [0.02] * 6, "rate_weight": [0.2] * 6, "end_twist_weight": [0.0]}


def reference_config(cfg: MPCConfig, problems: dict[str, np.ndarray]) -> MPCConfig:
    """``cfg`` with the cost weights ``problems``' reference plans were computed with (the solver settings stay ``cfg``'s)."""
    stored = {f: problems[f"cost_{f}"].astype(float).tolist() for f in COST_FIELDS if f"cost_{f}" in problems}
    return cfg.model_copy(update=stored or SHIPPED_REFERENCE_WEIGHTS)


def cost_weights(cfg: MPCConfig) -> dict[str, np.ndarray]:
    """``cfg``'s cost weights as the arrays a problem file stores beside its reference plans."""
    return {f"cost_{f}": np.asarray(getattr(cfg, f), dtype=float) for f in COST_FIELDS}


def former_config(cfg: MPCConfig) -> MPCConfig:
    """The solver the sums formulation replaced: condensed QP over the controls, OSQP rho 0.1, interval 25, scaling 10."""
    return cfg.model_copy(update={"formulation": "condensed", "osqp": cfg.osqp.model_copy(update=FORMER_OSQP)})


def record_problems(tasks: Sequence[str], controllers: Sequence[str], seed: int, duration_s: float, every: int,
                    runs_root: Path) -> dict[str, np.ndarray]:
    """Run one trial per (task, controller) and keep every ``every``-th tick's `LinearizedMPC.solve` inputs (float32)."""
    rows: list[dict] = []
    for trial, (task_name, controller) in enumerate((t, c) for t in tasks for c in controllers):
        task = load_task(task_name)
        if task.cell != "dual":
            raise ConfigError(f"bench mpc --record: task '{task_name}' is for the {task.cell} cell, not the dual cell")
        tick = [0]

        def wrap(rig, sensor, ctrl, _seed, trial=trial, task_name=task_name, controller=controller, tick=tick):
            reset = ctrl.reset

            def recording_reset(target) -> None:
                reset(target)
                mpc = ctrl.mpc
                solve = type(mpc).solve.__get__(mpc)

                def recording_solve(keypoints, target_m, f0, J, u_ref, u_prev, keypoint_weights=None, **kw):
                    if tick[0] % every == 0:
                        rows.append({"trial": trial, "task": task_name, "controller": controller,
                                     "keypoints": keypoints, "target": target_m, "f0": f0, "jacobian": J, "u_prev": u_prev,
                                     "grippers": kw["gripper_m"], "tool_axes": kw["tool_axes"], "start_axes": kw["start_axes"],
                                     "bases": kw["keepout_center_m"],
                                     "weights": np.full(mpc.N, mpc.config.keypoint_weight) if keypoint_weights is None else keypoint_weights,
                                     "fiber_length_m": mpc.fiber_length_m, "workspace_min_m": mpc.ws_lo,
                                     "workspace_max_m": mpc.ws_hi})
                    tick[0] += 1
                    return solve(keypoints, target_m, f0, J, u_ref, u_prev, keypoint_weights, **kw)

                mpc.solve = recording_solve

            ctrl.reset = recording_reset
            return rig, sensor, ctrl

        run_trial(task, TrialOptions(controller=controller, seed=seed, duration_s=duration_s, runs_root=runs_root, wrap=wrap))
    if not rows:
        raise ConfigError("bench mpc --record: the trials recorded no MPC solve")
    out = {name: np.stack([np.asarray(r[name], dtype=float) for r in rows]).astype(np.float32) for name in _INPUTS + _PER_TRIAL}
    out["trial"] = np.array([r["trial"] for r in rows])
    out["task"] = np.array([r["task"] for r in rows])
    out["controller"] = np.array([r["controller"] for r in rows])
    return out


def load_problems(path: Path) -> dict[str, np.ndarray]:
    """A problem file of `record_problems` (+ ``reference_controls``); bad files are a one-line `ConfigError`."""
    try:
        f = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as err:
        raise ConfigError(f"{path}: not a readable problem file ({err})") from None
    if not isinstance(f, np.lib.npyio.NpzFile):
        raise ConfigError(f"{path}: not a readable problem file (expected an .npz archive of arrays)")
    with f:
        data = {k: f[k] for k in f.files}
    missing = [k for k in (*_INPUTS, *_PER_TRIAL, "trial") if k not in data]
    if missing:
        raise ConfigError(f"{path}: problem file lacks {', '.join(missing)}")
    return data


def _trials(problems: dict[str, np.ndarray]) -> Iterator[np.ndarray]:
    """The problem indices of each recorded trial, in tick order."""
    trial = problems["trial"]
    for t in dict.fromkeys(trial.tolist()):
        yield np.flatnonzero(trial == t)


def _mpc(cfg: MPCConfig, problems: dict[str, np.ndarray], i: int) -> LinearizedMPC:
    """The MPC of the recorded problems: arms with the full twist (the recorded J's columns, 6 per arm)."""
    p = problems
    n_u = p["jacobian"].shape[-1]
    layout = ControlLayout.uniform(LINEAR + ANGULAR, n_u // len(LINEAR + ANGULAR))
    return LinearizedMPC(cfg, p["keypoints"].shape[1], layout.d, n_u, float(p["fiber_length_m"][i]), layout,
                         p["workspace_min_m"][i].astype(float), p["workspace_max_m"][i].astype(float))


def solve_problem(mpc: LinearizedMPC, problems: dict[str, np.ndarray], i: int):
    """Problem i through ``mpc`` (u_ref = u_prev, as the loop linearises at the previous twist)."""
    v = {k: problems[k][i].astype(float) for k in _INPUTS}
    return mpc.solve(v["keypoints"], v["target"], v["f0"], v["jacobian"], v["u_prev"], v["u_prev"], v["weights"],
                     gripper_m=v["grippers"], keepout_center_m=v["bases"], keepout_radius_m=mpc.config.base_keepout_radius_m,
                     tool_axes=v["tool_axes"], start_axes=v["start_axes"])


def replay(problems: dict[str, np.ndarray], configs: Sequence[MPCConfig]) -> list[dict[str, np.ndarray]]:
    """Every trial's problems in order through one MPC per config (problem by problem, the configs in turn); per config
    the plans (P, H, 12), wall and CPU times (s), iterations and statuses."""
    n = len(problems["trial"])
    out = [{"controls": None, "wall_s": np.zeros(n), "cpu_s": np.zeros(n), "iterations": np.zeros(n, int),
            "status": np.empty(n, dtype=object)} for _ in configs]
    for idx in _trials(problems):
        mpcs = [_mpc(cfg, problems, int(idx[0])) for cfg in configs]
        for i in idx:
            for mpc, o in zip(mpcs, out):
                c0 = time.thread_time()
                sol = solve_problem(mpc, problems, int(i))
                o["cpu_s"][i] = time.thread_time() - c0
                o["wall_s"][i] = sol.solve_time_s
                o["iterations"][i] = sol.iterations
                o["status"][i] = sol.status.value
                if o["controls"] is None:
                    o["controls"] = np.zeros((n, *sol.controls.shape))
                o["controls"][i] = sol.controls
    return out


def _summary(prefix: str, runs: list[dict[str, np.ndarray]]) -> dict:
    wall = np.concatenate([r["wall_s"] for r in runs]) * 1e3
    cpu = np.concatenate([r["cpu_s"] for r in runs]) * 1e3
    iters = runs[0]["iterations"]
    return {f"{prefix}solve_ms_p50": float(np.median(wall)), f"{prefix}solve_ms_p99": float(np.percentile(wall, 99)),
            f"{prefix}solve_ms_max": float(wall.max()), f"{prefix}solve_cpu_ms_p50": float(np.median(cpu)),
            f"{prefix}solve_cpu_ms_p99": float(np.percentile(cpu, 99)), f"{prefix}iterations_p50": float(np.median(iters)),
            f"{prefix}iterations_p99": float(np.percentile(iters, 99)), f"{prefix}statuses": dict(Counter(runs[0]["status"].tolist()))}


def bench_dual(cfg: MPCConfig, problems: dict[str, np.ndarray], repeat: int) -> dict:
    """Shipped vs former solver on the recorded problems (see the module docstring), both at the cost weights of the
    problems' reference plans (`reference_config`)."""
    cfg = reference_config(cfg, problems)
    runs = [replay(problems, [cfg, former_config(cfg)]) for _ in range(repeat)]
    new, old = [r[0] for r in runs], [r[1] for r in runs]
    out = {**_summary("", new), **_summary("former_", old)}
    out["speedup_p50"] = out["former_solve_ms_p50"] / out["solve_ms_p50"]
    out["plan_max_abs_diff_vs_former"] = float(np.abs(new[0]["controls"] - old[0]["controls"]).max())
    if "reference_controls" in problems:
        out["plan_max_abs_diff_vs_reference"] = float(np.abs(new[0]["controls"] - problems["reference_controls"]).max())
    m = _mpc(cfg, problems, 0)
    out.update(problems=len(problems["trial"]), trials=len(list(_trials(problems))), repeat=repeat,
               tasks=sorted(set(problems["task"].tolist())) if "task" in problems else [],
               controllers=sorted(set(problems["controller"].tolist())) if "controller" in problems else [],
               qp_variables=m.n_z, qp_constraints=m.n_con, qp_nnz_P=m._nnz_P, qp_nnz_A=m._nnz_A,
               formulation=cfg.formulation, horizon=cfg.horizon)
    return out
