"""`coiler bench latency`: tick latency per controller and per stage over seeded trials, optionally under a fixed load.

Every controller of the cell (or ``--controllers``) runs ``--seeds`` seeded trials of ``--duration`` simulated seconds
on each task (default: case1 for the planar cell, table1_a for the two-arm one), one at a time in this process; the
ticks of all its trials are pooled. Per controller: p50 / p99 / max of tick decision (perceive + control: frame to
twist), of its CPU time (``tick_decision_cpu_ms``: the same work without the time the OS gave other processes, which
tells a stall of the code from a loaded machine) and of tick compute (+ the motion generator's servo cycles), the
overruns, and ``perceive_ms_max_over_p50`` (the worst perceive against its median: the stall figure of issue 25, aim
≤ 5; ``perceive_cpu_ms_max_over_p50`` the same on CPU time, which a loaded machine does not inflate); per stage (render,
perceive, control, motion, physics, gc, perceive_cpu, decision_cpu, predict, plan) p50 / p99, pooled over every
controller (``stages``) and per controller.
``--realtime`` runs the trials paced by the wall clock (`coiler run --realtime`: the 20 ms solve cap, one compute
thread, the simulator's time discounted) and counts their overruns.

``--load N`` keeps N further trials (`coiler run` of the first task with pignn, seeds from 1000 on, in their own
processes with one compute thread each) running in parallel for the whole measurement: a fixed background load. The
JSON says the load and the 1-minute load average at the start and the end, since the figures depend on the machine.

Aims (issue 25, idle machine): planar tick decision p99 ≤ 8 ms and max ≤ 25 ms for every controller; perceive max ≤
5 × its median.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from coiler.controller_registry import check_cells, resolve, table_names
from coiler.core.checks import float_range, int_range, names, out_dir
from coiler.core.errors import ConfigError
from coiler.parallel import THREAD_ENV
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial

DEFAULT_TASKS = {"planar": "case1", "dual": "table1_a"}
STAGES = ("render", "perceive", "control", "motion", "physics", "gc", "perceive_cpu", "decision_cpu", "ctrl_predict_ms",
          "ctrl_plan_ms")
AIM_DECISION_P99_MS, AIM_DECISION_MAX_MS, AIM_PERCEIVE_MAX_OVER_P50 = 8.0, 25.0, 5.0
LOAD_SEED0 = 1000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cell", choices=("planar", "dual"), default="planar", help="the cell whose controllers to time")
    parser.add_argument("--controllers", type=names, default=None,
                        help="comma-separated controller names (default: every controller of the cell's table)")
    parser.add_argument("--tasks", type=names, default=None, help="comma-separated tasks of the cell (default: case1 / table1_a)")
    parser.add_argument("--seeds", type=int_range(1, 1000), default=2, help="seeds 0..N-1 per task and controller")
    parser.add_argument("--duration", type=float_range(0.0, 3600.0, lo_open=True, unit="s"), default=5.0,
                        help="simulated seconds per trial")
    parser.add_argument("--load", type=int_range(0, 64), default=0,
                        help="N further trials running in parallel throughout, as a fixed background load")
    parser.add_argument("--realtime", action="store_true", help="pace the measured trials by the wall clock (coiler run --realtime)")
    parser.add_argument("--runs", type=out_dir, default="runs", help="folder for the bench's run folders")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last stdout line")


def _pct(values, prefix: str) -> dict:
    a = np.asarray(values, float)
    if a.size == 0:
        return {f"{prefix}_p50": None, f"{prefix}_p99": None, f"{prefix}_max": None}
    return {f"{prefix}_p50": round(float(np.percentile(a, 50)), 3), f"{prefix}_p99": round(float(np.percentile(a, 99)), 3),
            f"{prefix}_max": round(float(a.max()), 3)}


def _ratio(values: np.ndarray) -> float | None:
    """The worst value over the median (None without values)."""
    return round(float(values.max() / np.median(values)), 3) if values.size else None


def _stage_name(key: str) -> str:
    return key.replace("ctrl_", "").replace("_ms", "")


def stage_figures(ticks: list[dict]) -> dict:
    """``<stage>_ms_p50`` / ``_p99`` over the ticks' ``timings_ms`` (stages a tick does not have are left out)."""
    out = {}
    for key in STAGES:
        vals = [t["timings_ms"][key] for t in ticks if key in t["timings_ms"]]
        if vals:
            f = _pct(vals, f"{_stage_name(key)}_ms")
            out.update({k: v for k, v in f.items() if not k.endswith("_max")})
    return out


def controller_figures(ticks: list[dict], summaries: list[dict]) -> dict:
    """One controller's pooled ticks: decision and compute percentiles, perceive's worst over its median, overruns."""
    decision = [t["timings_ms"]["perceive"] + t["timings_ms"]["control"] for t in ticks]
    perceive = np.asarray([t["timings_ms"]["perceive"] for t in ticks], float)
    perceive_cpu = np.asarray([t["timings_ms"]["perceive_cpu"] for t in ticks if "perceive_cpu" in t["timings_ms"]], float)
    out = {"trials": len(summaries), "ticks": len(ticks), **_pct(decision, "tick_decision_ms"),
           **_pct([t["timings_ms"]["decision_cpu"] for t in ticks if "decision_cpu" in t["timings_ms"]], "tick_decision_cpu_ms"),
           **_pct([t["compute_ms"] for t in ticks], "tick_compute_ms"),
           "perceive_ms_max_over_p50": _ratio(perceive), "perceive_cpu_ms_max_over_p50": _ratio(perceive_cpu),
           "overruns": int(sum(s["overruns"] for s in summaries)),
           "solver_timeouts": int(sum(s.get("solver_timeouts", 0) for s in summaries)),
           "successes": int(sum(bool(s["success"]) for s in summaries)), "stages": stage_figures(ticks)}
    return out


def _read_ticks(run_dir: Path) -> list[dict]:
    with open(run_dir / "ticks.jsonl", encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]


class BackgroundLoad:
    """N `coiler run` processes kept running (each restarted when its trial ends) until `stop`."""

    def __init__(self, n: int, task: str, runs: Path) -> None:
        self.n, self.task, self.runs = n, task, runs
        self._env = {**os.environ, **THREAD_ENV}
        self._procs: list[subprocess.Popen] = []
        self._next_seed = LOAD_SEED0
        self.started = 0

    def _spawn(self) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "coiler.cli", "run", "--task", self.task, "--controller", "pignn",
               "--seed", str(self._next_seed), "--runs", str(self.runs), "--json"]
        self._next_seed += 1
        self.started += 1
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=self._env)

    def __enter__(self) -> BackgroundLoad:
        self._procs = [self._spawn() for _ in range(self.n)]
        return self

    def keep_up(self) -> None:
        """Restart the trials that ended (the load stays at N)."""
        self._procs = [p if p.poll() is None else self._spawn() for p in self._procs]

    def __exit__(self, *exc) -> None:
        for p in self._procs:
            if p.poll() is None:
                p.terminate()  # SIGTERM: the trial brakes, writes its folder and exits 143
        for p in self._procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def run(args: argparse.Namespace) -> dict:
    controllers = args.controllers or table_names(dual=args.cell == "dual")
    for c in controllers:
        resolve(c)  # one-line error for an unknown name, before any trial
    task_names = args.tasks or [DEFAULT_TASKS[args.cell]]
    tasks = [load_task(t) for t in task_names]
    for t in tasks:
        if t.cell != args.cell:
            raise ConfigError(f"--tasks: task '{t.name}' is for the {t.cell} cell, not --cell {args.cell}")
    check_cells(controllers, tasks)
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    root = args.runs / f"bench_latency_{stamp}"
    (root / "load").mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    per_ctrl: dict[str, dict] = {}
    all_ticks: list[dict] = []
    with BackgroundLoad(args.load, tasks[0].name, root / "load") as load:
        if args.load:
            time.sleep(2.0)  # the load's processes past their imports before the first measured tick
        for ctrl in controllers:
            ticks, summaries = [], []
            for task in tasks:
                for seed in range(args.seeds):
                    load.keep_up()
                    s = run_trial(task, TrialOptions(controller=ctrl, seed=seed, realtime=args.realtime, duration_s=args.duration,
                                                     runs_root=root / "trials", command="coiler bench latency"))
                    summaries.append(s)
                    ticks += _read_ticks(Path(s["run_dir"]))
                    print(f"bench latency: {ctrl} {task.name} seed {seed}: decision p99 {s['tick_decision_ms_p99']:.1f} ms, "
                          f"max {s['tick_decision_ms_max']:.1f} ms, overruns {s['overruns']}", file=sys.stderr, flush=True)
            per_ctrl[ctrl] = controller_figures(ticks, summaries)
            all_ticks += ticks
        load_trials_started = load.started
    out = {"cell": args.cell, "tasks": task_names, "seeds": args.seeds, "duration_s": args.duration, "realtime": args.realtime,
           "load_trials": args.load, "load_trials_started": load_trials_started,
           "controllers": per_ctrl, "stages": stage_figures(all_ticks)}
    if args.cell == "planar":
        out["aims_met"] = {
            "tick_decision_ms_p99": all(r["tick_decision_ms_p99"] <= AIM_DECISION_P99_MS for r in per_ctrl.values()),
            "tick_decision_ms_max": all(r["tick_decision_ms_max"] <= AIM_DECISION_MAX_MS for r in per_ctrl.values()),
        }
    out["perceive_stall_free"] = all(r["perceive_ms_max_over_p50"] <= AIM_PERCEIVE_MAX_OVER_P50 for r in per_ctrl.values())
    out["perceive_cpu_stall_free"] = all((r["perceive_cpu_ms_max_over_p50"] or 0.0) <= AIM_PERCEIVE_MAX_OVER_P50
                                         for r in per_ctrl.values())
    out["load_avg_1min_at_start"] = round(load0, 2)
    out["load_avg_1min_at_end"] = round(os.getloadavg()[0], 2)
    out["bench_dir"] = str(root)
    return out
