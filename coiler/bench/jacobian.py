"""`coiler bench jacobian`: every model's Jacobian against the rig's own finite-difference Jacobian (evaluation only).

States come from the suites' own trials: a driving controller (``--drive``, default pignn) runs each task and seed as
`coiler run` would (same set-up, rig, perception and loop, lockstep); every ``--every`` ticks of its first ``--ticks``
the tick is paused after the driver has chosen its twist u0. There the rig's Jacobian is measured by central
differences: the rig and the motion generator are saved (`sim_rig.snapshot`, `TwistMotion.snapshot`), each twist
component i is perturbed to u0 ± h_i·e_i for one tick, the rig's true keypoints are read one tick later, and
J_i = (X⁺ − X⁻) / (2·h_i·dt): keypoint velocity per unit twist ((m/s) per m/s or per rad/s), the unit of the models'
J in Ẋ ≈ f0 + J·(u − u_ref). Then both are restored and the trial goes on unchanged.

How the perturbed twist reaches the rig (``--through``):

- ``twist`` (default): each TCP is moved along exactly the constant twist for the tick (`TwistPlant`): the fiber's
  response to the gripper's actual motion, the Jacobian a model of the fiber is meant to have. Converged in h: the
  relative change of the rig's J when h halves from 8× to ¼× the default is ≤ 6·10⁻⁴ on table1_d and 0.4–8 % on the
  planar cell (table friction); ``step_check`` reports it on every run.
- ``motion``: u0 ± h·e_i is commanded through the loop's motion generator (`RigPlant`), shaping lag and all. Not a
  Jacobian everywhere: where the generator's joint-limit filter switches on and off between u0 + h and u0 − h (seen
  on table1_d), the tool's one-tick displacement jumps by ~0.4 mm and the difference quotient grows as h shrinks.

Every model (``--models``, default every table controller of the cell but online_learning) is linearised at the same
observation (the driver's perceived history and gripper poses) at u_ref = the previous twist, as the MPC does. Each
model's source is fed every tick of the trial (probe, then linearise), so gnn_online_residual's correction learns from
the driver's motion, not its own. online_learning (by name only) has a Jacobian only along its own trial: it fits J to
its own probes, and fed the driver's twists instead the fit is rank-deficient; a source whose J is still zero (while
probing) has no Jacobian at that state and is not counted there.

Columns are grouped (planar: translation vx, vy and rotation ωz; two-arm: each arm's translation and rotation) and per
group and state two figures compare a model's block J_g with the rig's: the norm ratio ‖J_g‖_F / ‖J_g,rig‖_F (1: the
right gain; < 1: the model thinks the fiber moves less than it does) and the cosine between the two blocks (1: the
right direction). JSON: ``models.<name>.groups.<group>.norm_ratio_median``, ``cosine_median`` (and quartiles, the
RMS column norm), ``rig.groups.<group>.column_norm_median``, and ``step_check``: the relative change of the rig's J
when h halves, at the first ``--h-check`` states of each trial.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from collections import deque
from pathlib import Path
from typing import Protocol

import numpy as np

from coiler import controller_registry
from coiler.controller_registry import ControllerContext, check_cells, resolve, table_names
from coiler.core.checks import float_range, int_range, names
from coiler.core.config import config_root, load
from coiler.core.errors import ConfigError
from coiler.loop import LoopConfig
from coiler.servo import stream_twist
from coiler.suites import load_suite
from coiler.tasks import load_task
from coiler.trial import TrialOptions, cell_setup, load_mpc_config

#: model sources whose Jacobian exists only along their own trial: online_learning fits J to its own probes, so fed
#: another controller's twists its fit is rank-deficient (measured on the planar cell: norm ratio ~2400, cosine −0.2)
NEEDS_OWN_TRIAL = ("online_learning",)
PLANTS_HELP = {"twist": "each TCP moved along exactly u0 ± h·e_i for the tick (the fiber's response to the gripper's motion)",
               "motion": "u0 ± h·e_i commanded through the loop's motion generator (its shaping lag and limit branches included)"}
CELL_TASKS = {"planar": ["case1", "case4"], "dual": None}  # dual: the table1 suite's tasks
#: column groups by cell: planar (vx, vy, ωz); two-arm: per arm (v, ω) in `coiler.core.types.DUAL_TWIST` order
GROUPS = {
    "planar": {"translation": [0, 1], "rotation": [2]},
    "dual": {"arm0_translation": [0, 1, 2], "arm0_rotation": [3, 4, 5],
             "arm1_translation": [6, 7, 8], "arm1_rotation": [9, 10, 11]},
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cell", choices=("planar", "dual"), default="dual", help="the cell (default: the two-arm cell)")
    parser.add_argument("--models", type=names, default=None,
                        help="comma-separated controllers whose model to compare (default: every table controller of the cell but "
                             "online_learning, which has a Jacobian only along its own trial)")
    parser.add_argument("--tasks", type=names, default=None,
                        help="tasks whose trials give the states (default: planar case1,case4; dual the table1 suite's)")
    parser.add_argument("--seeds", type=int_range(1, 1000), default=1, help="seeds 0..N-1 per task")
    parser.add_argument("--models-dir", type=Path, default=None,
                        help="compare the models of this folder (its own manifest.json) instead of the shipped ones; the "
                             "driver keeps the shipped model, so the states are the same as without it")
    parser.add_argument("--drive", default="pignn", help="the controller that drives the trials (default pignn)")
    parser.add_argument("--ticks", type=int_range(1, 3000), default=40, help="driven ticks per trial")
    parser.add_argument("--every", type=int_range(1, 1000), default=4, help="a state every K ticks from tick 0")
    parser.add_argument("--h-linear", type=float_range(0.0, 0.1, lo_open=True, unit="m/s"), default=0.01,
                        help="finite-difference step of the linear twist components (m/s)")
    parser.add_argument("--h-angular", type=float_range(0.0, 1.0, lo_open=True, unit="rad/s"), default=0.1,
                        help="finite-difference step of the angular twist components (rad/s)")
    parser.add_argument("--through", choices=tuple(PLANTS_HELP), default="twist",
                        help="; ".join(f"{k}: {v}" for k, v in PLANTS_HELP.items()))
    parser.add_argument("--h-check", type=int_range(0, 1000), default=1,
                        help="states per trial (the first ones) where the rig's J is also taken at h/2 (step check)")


# ------------------------------------------------------------------------------------------- the measurement itself
class Plant(Protocol):
    """What the finite differences need: a state to save and restore, and one tick of a command."""

    dt_s: float

    def save(self) -> object: ...

    def restore(self, state: object) -> None: ...

    def tick(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u`` for one tick; the true keypoints after it, flattened (N·d,)."""
        ...


def fd_jacobian(plant: Plant, u0: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The plant's Jacobian (N·d, n_u) at its current state and command ``u0`` by central differences with the
    per-component ``steps``: J_i = (X(u0 + h_i e_i) − X(u0 − h_i e_i)) / (2 h_i dt). The plant is left in its state."""
    u0 = np.asarray(u0, float)
    state = plant.save()
    cols = []
    try:
        for i, h in enumerate(np.asarray(steps, float)):
            e = np.zeros_like(u0)
            e[i] = h
            xs = []
            for sign in (1.0, -1.0):
                plant.restore(state)
                xs.append(np.asarray(plant.tick(u0 + sign * e), float).reshape(-1))
            cols.append((xs[0] - xs[1]) / (2.0 * h * plant.dt_s))
    finally:
        plant.restore(state)
    return np.stack(cols, axis=1)


def compare_groups(J_model: np.ndarray, J_rig: np.ndarray, groups: dict[str, list[int]]) -> dict[str, dict]:
    """Per column group: norm ratio ‖J_model,g‖_F / ‖J_rig,g‖_F, cosine of the two blocks, and both blocks' RMS
    column norms (a group's typical column: keypoint speed per unit twist)."""
    out = {}
    for name, cols in groups.items():
        a, b = np.asarray(J_model, float)[:, cols], np.asarray(J_rig, float)[:, cols]
        na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
        out[name] = {"norm_ratio": na / nb if nb > 0 else float("nan"),
                     "cosine": float(np.sum(a * b) / (na * nb)) if na > 0 and nb > 0 else float("nan"),
                     "column_norm": na / np.sqrt(len(cols)), "rig_column_norm": nb / np.sqrt(len(cols))}
    return out


def summarise(per_state: list[dict[str, dict]]) -> dict:
    """Medians and quartiles over states of each group's figures (states where the model had a Jacobian)."""
    out = {}
    for group in (per_state[0] if per_state else {}):
        ratios = np.array([s[group]["norm_ratio"] for s in per_state])
        cos = np.array([s[group]["cosine"] for s in per_state])
        norms = np.array([s[group]["column_norm"] for s in per_state])
        out[group] = {"norm_ratio_median": _q(ratios, 50), "norm_ratio_p25": _q(ratios, 25), "norm_ratio_p75": _q(ratios, 75),
                      "cosine_median": _q(cos, 50), "cosine_p25": _q(cos, 25), "cosine_p75": _q(cos, 75),
                      "column_norm_median": _q(norms, 50)}
    return out


def _q(values: np.ndarray, pct: float) -> float | None:
    v = values[np.isfinite(values)]
    return round(float(np.percentile(v, pct)), 4) if v.size else None


# ------------------------------------------------------------------------------------------- the rig as a plant
class RigPlant:
    """The trial's rig and motion generator (the loop's: one command per arm) as a `Plant`: one tick = the loop's servo
    stream of a twist."""

    def __init__(self, rig, motion, servo_steps: int, servo_dt_s: float, dim: int, dt_s: float) -> None:
        from sim_rig import snapshot

        self._snap = snapshot
        self.rig, self.motion, self.dim, self.dt_s = rig, motion, dim, dt_s
        self.servo_steps, self.servo_dt_s = servo_steps, servo_dt_s
        self._send = rig.command_arms  # the loop's motion generator: one command per arm
        self._saved: list = []

    def save(self):
        state = (self._snap.save(self.rig), self.motion.snapshot())
        self._saved.append(state[0])
        return state

    def restore(self, state) -> None:
        self._snap.restore(self.rig, state[0])
        self.motion.restore(state[1])

    def tick(self, u: np.ndarray) -> np.ndarray:

        stream_twist(self.rig, self.motion, np.asarray(u, float), self.servo_steps, self.servo_dt_s, send=self._send)
        return self.rig.truth().keypoints_m[:, : self.dim].reshape(-1)

    def free(self) -> None:
        for s in self._saved:
            self._snap.discard(self.rig, s)
        self._saved = []


class TwistPlant(RigPlant):
    """The rig as a `Plant` driven at the twist level: one tick moves each TCP along exactly the constant twist
    (p(t) = p0 + t·v, R(t) = exp(t·[ω]) R0, from its pose at the tick's start; planar: (vx, vy, ωz) in the TCP's
    plane) by servo setpoints at the servo rate, without the motion generator's shaping. Its Jacobian is the fiber's
    response to the gripper's actual motion."""

    def tick(self, u: np.ndarray) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        from coiler.bench.rig_dual import arm_servo_command

        u = np.asarray(u, float)
        arms = list(getattr(self.rig, "arms", None) or [self.rig.arm])
        if len(arms) == 1:  # planar (vx, vy, ωz) as a spatial twist of the one TCP
            u = np.array([u[0], u[1], 0.0, 0.0, 0.0, u[2]])
        starts = [np.asarray(s.positions_rad, float) for s in self.rig.joint_states()]
        poses = [arm.tcp_transform(q) for arm, q in zip(arms, starts)]
        for k in range(1, self.servo_steps + 1):
            t = k * self.servo_dt_s
            cmds = []
            for i, (arm, state, T0) in enumerate(zip(arms, self.rig.joint_states(), poses)):
                v, w = u[6 * i:6 * i + 3], u[6 * i + 3:6 * i + 6]
                cmds.append(arm_servo_command(arm, np.asarray(state.positions_rad, float), T0[:3, 3] + t * v,
                                              Rotation.from_rotvec(t * w).as_matrix() @ T0[:3, :3], self.servo_dt_s))
            self._send(cmds)
            self.rig.advance(self.servo_dt_s)
        return self.rig.truth().keypoints_m[:, : self.dim].reshape(-1)


PLANTS = {"twist": TwistPlant, "motion": RigPlant}


class _Shadow:
    """One model's source fed every tick of the driven trial, with its own history of the perceived keypoints."""

    def __init__(self, name: str, source) -> None:
        self.name, self.source = name, source
        self.history: deque = deque(maxlen=max(2, int(source.history_len)))

    def reset(self) -> None:
        self.source.reset()
        self.history.clear()

    def jacobian(self, obs) -> np.ndarray | None:
        """Probe, then linearise at the previous twist (as `MpcShapeController`); None if it has no Jacobian yet."""
        now = obs.history_m[-1]
        if not self.history:
            self.history.extend([now] * self.history.maxlen)
        else:
            self.history.append(now)
        own = dataclasses.replace(obs, history_m=np.stack(self.history))
        self.source.probe(own)
        _, J, _ = self.source.linearize(own, np.asarray(obs.previous_twist, float))
        J = np.asarray(J, float)
        return J if np.any(J) and np.all(np.isfinite(J)) else None


class _Sampler:
    """Wraps the driving controller: at the sampled ticks, after it decided, measure the rig's and every model's J."""

    def __init__(self, inner, shadows: list[_Shadow], sample_ticks: set[int], measure) -> None:
        self.inner, self.shadows, self.sample_ticks, self.measure = inner, shadows, sample_ticks, measure
        self.k = 0

    @property
    def history_len(self) -> int:
        return self.inner.history_len

    def reset(self, target) -> None:
        self.inner.reset(target)
        for s in self.shadows:
            s.reset()
        self.k = 0

    def step(self, obs):
        decision = self.inner.step(obs)
        models = {s.name: s.jacobian(obs) for s in self.shadows}
        u0 = np.asarray(decision.twist, float)
        if self.k in self.sample_ticks and str(decision.status) == "ok" and np.all(np.isfinite(u0)):
            self.measure(self.k, u0, models)
        self.k += 1
        return decision


def _steps(task, h_lin: float, h_ang: float) -> np.ndarray:
    """The finite-difference step per control (n_u,): ``h_ang`` for each arm's angular components, ``h_lin`` for the
    linear ones, from the task's twist layout."""
    return np.array([h_ang if name.endswith("_rad_s") else h_lin for name in task.cell_config.twist_layout])


def measure_trial(task, seed: int, drive: str, model_names: list[str], ticks: int, every: int, steps: np.ndarray,
                  h_check: int, sources: dict, through: str = "twist") -> tuple[list[dict], list[dict], list[dict]]:
    """One driven trial: per sampled state the model comparisons {model: groups}, the rig's groups, and step checks."""

    groups = GROUPS[task.cell]
    dim = task.config.dimension
    comparisons: list[dict] = []
    rig_groups: list[dict] = []
    checks: list[dict] = []
    loop_ref: dict = {}
    shadows = [_Shadow(n, sources[n]) for n in model_names]

    def measure(k: int, u0: np.ndarray, models: dict) -> None:
        loop = loop_ref["loop"]
        plant = PLANTS[through](loop.rig, loop.motion, loop.servo_steps, loop.servo_dt_s, dim, loop.period_s)
        try:
            J_rig = fd_jacobian(plant, u0, steps)
            if len(checks) < h_check:
                J_half = fd_jacobian(plant, u0, 0.5 * steps)
                checks.append({g: float(np.linalg.norm(J_half[:, c] - J_rig[:, c]) / max(np.linalg.norm(J_rig[:, c]), 1e-12))
                               for g, c in groups.items()})
        finally:
            plant.free()
        rig_groups.append(compare_groups(J_rig, J_rig, groups))
        comparisons.append({n: (None if J is None else compare_groups(J, J_rig, groups)) for n, J in models.items()})

    def wrap(rig, sensor, controller, _seed):
        return rig, sensor, _Sampler(controller, shadows, set(range(0, ticks, every)), measure)

    loop_cfg = load(LoopConfig, config_root() / "loop.yaml")
    opts = TrialOptions(controller=drive, seed=seed, wrap=wrap)
    setup, _ = cell_setup(task, opts, loop_cfg, load_mpc_config(realtime=False))
    try:
        loop_ref["loop"] = setup.loop
        setup.loop.run(ticks / loop_cfg.tick_hz)
    finally:
        setup.rig.close()
    return comparisons, rig_groups, checks


def build_sources(task, model_names: list[str], models_dir: Path | None = None) -> dict:
    """Each named controller's model source for the task (the registry's own builds; models from ``models_dir``, None:
    the shipped folder)."""

    mpc = load_mpc_config(realtime=False)
    out = {}
    for name in model_names:
        built = controller_registry.build(name, ControllerContext(task, task.n_u, mpc, models_dir=models_dir))
        source = getattr(built.controller, "source", None)
        if source is None:

            raise ConfigError(f"--models: controller '{name}' has no model source (JacobianSource) to compare")
        out[name] = source
    return out


def run(args: argparse.Namespace) -> dict:
    import torch


    torch.set_num_threads(1)
    cell = args.cell
    task_names = args.tasks or CELL_TASKS[cell] or load_suite("table1").tasks
    tasks = [load_task(t) for t in task_names]
    for t in tasks:
        if t.cell != cell:
            raise ConfigError(f"--tasks: task '{t.name}' runs on the {t.cell} cell, not --cell {cell}")
    model_names = args.models or [n for n in table_names(cell == "dual") if n not in NEEDS_OWN_TRIAL]
    for n in [*model_names, args.drive]:
        resolve(n)
    check_cells([*model_names, args.drive], tasks)
    steps = _steps(tasks[0], args.h_linear, args.h_angular)
    t0 = time.perf_counter()
    per_model: dict[str, list] = {n: [] for n in model_names}
    rig_all: list[dict] = []
    checks: list[dict] = []
    for task in tasks:
        sources = build_sources(task, model_names, getattr(args, "models_dir", None))
        for seed in range(args.seeds):
            comps, rig_groups, chk = measure_trial(task, seed, args.drive, model_names, args.ticks, args.every, steps,
                                                   args.h_check, sources, args.through)
            rig_all += rig_groups
            checks += chk
            for c in comps:
                for n, g in c.items():
                    if g is not None:
                        per_model[n].append(g)
    groups = list(GROUPS[cell])
    rig = {g: {"column_norm_median": _q(np.array([s[g]["rig_column_norm"] for s in rig_all]), 50)} for g in groups}
    step_check = {g: {"relative_change_median": _q(np.array([c[g] for c in checks]), 50),
                      "relative_change_max": _q(np.array([c[g] for c in checks]), 100)} for g in groups} if checks else {}
    return {
        "cell": cell, "tasks": task_names, "seeds": args.seeds, "drive": args.drive, "ticks": args.ticks, "every": args.every,
        "states": len(rig_all), "through": args.through,
        "h_linear_m_s": args.h_linear, "h_angular_rad_s": args.h_angular,
        "step_check": {"states": len(checks), "groups": step_check},
        "rig": {"groups": rig},
        "models": {n: {"states": len(v), "groups": summarise(v)} for n, v in per_model.items()},
        "wall_s": round(time.perf_counter() - t0, 1), "load_average_1min": round(os.getloadavg()[0], 2),
    }
