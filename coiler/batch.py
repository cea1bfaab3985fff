"""Batches of headless trials (the paper's tables): every controller on the same tasks and seeds, aggregated.

Aggregates per (task, controller), as in the paper's Tables 1-2: successes / trials, average task error (cm) and average
task time (s). The paper does not say whether the averages cover failed trials; we report the task error over all trials
(``task_error_cm_mean``) and over successful ones (``task_error_cm_mean_success``), and the task time over the trials that
reached the tolerance (``task_time_s_mean``), with how many those were.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial


def _mean(values: list) -> float | None:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def aggregate(summaries: list[dict]) -> dict:
    """Table row of one (task, controller) from its trial summaries."""
    ok = [s for s in summaries if s["success"]]
    reached = [s["task_time_s"] for s in summaries if s["task_time_s"] is not None]
    return {
        "trials": len(summaries),
        "successes": len(ok),
        "success_rate": f"{len(ok)}/{len(summaries)}",
        "task_error_cm_mean": _mean([s["task_error_cm"] for s in summaries]),
        "task_error_cm_mean_success": _mean([s["task_error_cm"] for s in ok]),
        "task_time_s_mean": _mean(reached),
        "task_time_reached": len(reached),
        "tick_compute_ms_p99_max": max((s["tick_compute_ms_p99"] or 0.0) for s in summaries) if summaries else None,
        "overruns": int(sum(s["overruns"] for s in summaries)),
        "wall_over_sim": _mean([s["wall_time_s"] / s["sim_time_s"] for s in summaries if s["sim_time_s"] > 0]),
        "seeds": [s["seed"] for s in summaries],
    }


def run_batch(tasks: list[str], controllers: list[str], seeds: list[int], runs_root: Path, video: bool = False) -> dict:
    """Run every (task, controller, seed); returns {"table": {task: {controller: row}}, "trials": [...]}."""
    loaded = [load_task(t) for t in tasks]  # fail on a bad name before any trial runs
    table: dict = {}
    trials: list[dict] = []
    total = len(loaded) * len(controllers) * len(seeds)
    i = 0
    for task in loaded:
        for ctrl in controllers:
            rows = []
            for seed in seeds:
                i += 1
                s = run_trial(task, TrialOptions(controller=ctrl, seed=seed, runs_root=runs_root, video=video,
                                                 command=f"batch {task.name} {ctrl} seed {seed}"))
                t = "-" if s["task_time_s"] is None else f"{s['task_time_s']:.1f}s"
                print(f"[{i}/{total}] {task.name} {ctrl:20s} seed {seed}: {'ok  ' if s['success'] else 'FAIL'} "
                      f"error {s['task_error_cm']:.2f} cm, time {t} ({s['reason']})", file=sys.stderr, flush=True)
                rows.append(s)
                trials.append({k: s[k] for k in ("task", "controller", "seed", "success", "reason", "task_error_cm",
                                                  "task_time_s", "tick_compute_ms_p99", "overruns", "wall_time_s", "sim_time_s", "run_dir")})
            table.setdefault(task.name, {})[ctrl] = aggregate(rows)
    return {"table": table, "trials": trials}


def format_table(table: dict) -> str:
    """The batch as a text table like the paper's (one block per task)."""
    lines = []
    for task, rows in table.items():
        lines.append(f"{task}:  {'method':22s} {'success':>8s} {'error cm (all / succ.)':>24s} {'time s':>8s}")
        for ctrl, r in rows.items():
            e_all = "-" if r["task_error_cm_mean"] is None else f"{r['task_error_cm_mean']:.3f}"
            e_ok = "-" if r["task_error_cm_mean_success"] is None else f"{r['task_error_cm_mean_success']:.3f}"
            t = "-" if r["task_time_s_mean"] is None else f"{r['task_time_s_mean']:.2f}"
            lines.append(f"{'':7s}{ctrl:22s} {r['success_rate']:>8s} {e_all + ' / ' + e_ok:>24s} {t:>8s}")
    return "\n".join(lines)
