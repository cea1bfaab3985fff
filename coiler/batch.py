"""Batches of headless trials (the paper's tables): every controller on the same tasks and seeds, aggregated.

Aggregates per (task, controller), as in the paper's Tables 1-2: successes / trials, average task error (cm) and average
task time (s). The paper does not say whether the averages cover failed trials; we report the task error over all trials
(``task_error_cm_mean``) and over successful ones (``task_error_cm_mean_success``), and the task time over the trials that
reached the tolerance (``task_time_s_mean``), with how many those were.

A batch lives in a folder (see `coiler.result_store` for its layout): each finished trial's record is written as it
finishes, a rerun of the same command resumes (only trials without a valid record run), and the table is rebuilt from
the records at any time (`coiler report DIR`).

A crash is a row, not the end of the batch: a trial that raises, or whose worker process dies (SIGKILL, out of memory),
gets a record of a failed trial with ``reason`` "crashed: <one line>" and ``crashed: true``, its run folder gets
``traceback.txt`` (and a summary.json if it had none), and the batch goes on (`coiler.parallel`: only the dead worker's
one trial is the crash; the others in flight carry on, and a fresh worker takes its place). A crashed record counts as a
finished, failed trial on resume; ``retry_crashed`` (``coiler trials --retry-crashed``) runs those trials again. The
table counts crashes as failures, per row (``crashes``) and by name (``crashes`` list of the result).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

import coiler
from coiler import crash_inject
from coiler.batch_plot import plot_table
from coiler.cache import atomic_write_text
from coiler.controller_registry import check_cells
from coiler.core.checks import check_writable_dir
from coiler.core.errors import ConfigError, DataError
from coiler.online_adapt import split_label
from coiler.parallel import JobCrash, Runner
from coiler.report import to_json
from coiler.result_store import KeyMaker, ResultStore, TrialKey, task_sha256
from coiler.run_folder import batch_run_dir, write_summary
from coiler.stopping import HOLD, StopProtocol
from coiler.tasks import Task, load_task
from coiler.trial import TrialOptions, run_trial

MANIFEST_FORMAT = "coiler.batch"
TRIAL_FIELDS = ("task", "controller", "seed", "success", "reason", "task_error_cm", "task_time_s", "tick_compute_ms_p99",
                "tick_decision_ms_p99", "overruns", "wall_time_s", "sim_time_s", "run_dir", "crashed", "task_e_p_cm2",
                "protocol")
TRACEBACK_NAME = "traceback.txt"


def _mean(values: list) -> float | None:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def aggregate(summaries: list[dict]) -> dict:
    """Table row of one (task, controller) from its trial summaries."""
    ok = [s for s in summaries if s["success"]]
    crashed = [s for s in summaries if s.get("crashed")]
    reached = [s["task_time_s"] for s in summaries if s["task_time_s"] is not None]
    return {
        "trials": len(summaries),
        "successes": len(ok),
        "success_rate": f"{len(ok)}/{len(summaries)}",
        "crashes": len(crashed),
        "crashed_seeds": [s["seed"] for s in crashed],
        "task_error_cm_mean": _mean([s["task_error_cm"] for s in summaries]),
        "task_error_cm_mean_success": _mean([s["task_error_cm"] for s in ok]),
        "task_e_p_cm2_mean": _mean([s.get("task_e_p_cm2") for s in summaries]),  # E_p (paper eq 17) beside it
        "task_time_s_mean": _mean(reached),
        "task_time_reached": len(reached),
        "tick_compute_ms_p99_max": max((s["tick_compute_ms_p99"] or 0.0) for s in summaries) if summaries else None,
        "overruns": int(sum(s["overruns"] for s in summaries)),
        "wall_over_sim": _mean([s["wall_time_s"] / s["sim_time_s"] for s in summaries if s["sim_time_s"] > 0]),
        "seeds": [s["seed"] for s in summaries],
        **_reel_columns(summaries),
    }


def _reel_columns(summaries: list[dict]) -> dict:
    """Reel tasks' columns (`coiler.reel_metrics`): trials that bent the fiber below its minimum bend radius, and the mean
    wrap-angle error (deg, last second); nothing for rows without a reel trial."""
    reels = [s["reel"] for s in summaries if s.get("reel")]
    if not reels:
        return {}
    return {"bend_radius_violations": sum(bool(r["bend_radius_violation"]) for r in reels),
            "wrap_error_deg_mean": _mean([r["wrap_error_deg"] for r in reels])}


@dataclass(frozen=True)
class TrialJob:
    """One trial of a batch, as sent to a worker."""

    task: Task
    controller: str
    seed: int
    duration_s: float | None
    runs_root: Path
    key: str
    models_dir: Path | None = None
    run_dir: Path | None = None  # the trial's run folder, named before it starts (None: a new one under runs_root)
    stop: StopProtocol = HOLD


def run_trial_job(job: TrialJob) -> dict:
    """Run one batch trial (in whatever process the backend chose); returns its summary. A controller label
    "NAME+online" (`coiler.online_adapt.trial_label`) runs NAME with --adapt online; the summary names the label."""
    name, adapt = split_label(job.controller)
    s = run_trial(job.task, TrialOptions(controller=name, seed=job.seed, runs_root=job.runs_root, adapt=adapt,
                                         duration_s=job.duration_s, models_dir=job.models_dir, run_dir=job.run_dir,
                                         stop=job.stop,
                                         command=f"batch {job.task.name} {job.controller} seed {job.seed} (key {job.key})"))
    s["controller"] = job.controller
    return s


def plan_batch(tasks: list[str], controllers: list[str], seeds: list[int], duration_s: float | None = None,
               models_dir: Path | None = None, stop: StopProtocol = HOLD) -> list[tuple[TrialKey, Task]]:
    """Every (task, controller, seed) in table order with its key; a bad task or controller, a planar-only controller
    for a two-arm task, or a task no model of ``models_dir`` (default the shipped folder) fits, fails here, before any
    trial."""
    loaded = [load_task(t) for t in tasks]
    by_name: dict[str, Task] = {}
    for task in loaded:
        other = by_name.setdefault(task.name, task)
        if task_sha256(other) != task_sha256(task):
            raise ConfigError(f"--tasks: {other.source} and {task.source} are different tasks with the same name "
                              f"'{task.name}': rename one (the table is per task name)")
    check_cells(controllers, loaded)
    keys = KeyMaker(models_dir)
    plan, seen = [], set()
    for task in loaded:
        for ctrl in controllers:
            for seed in seeds:
                key = keys(task, ctrl, seed, duration_s, stop.record())
                if key.key not in seen:  # a task, controller or seed given twice runs once
                    seen.add(key.key)
                    plan.append((key, task))
    return plan


def crash_summary(key: TrialKey, crash: JobCrash, run_dir: Path) -> dict:
    """The record of a trial that crashed: a failed trial without figures (its error and times are None, so the table's
    means skip it), with what ended it."""
    return {"task": key.task, "controller": key.controller, "seed": key.seed, "success": False,
            "reason": f"crashed: {crash.message}", "crashed": True,
            "crash": {"kind": crash.kind, "message": crash.message, "error_type": crash.error_type,
                      "exit_code": crash.exit_code, "exit_signal": crash.exit_signal, "pid": crash.pid,
                      "traceback_file": str(run_dir / TRACEBACK_NAME)},
            "task_error_cm": None, "task_time_s": None, "tick_compute_ms_p99": None, "tick_decision_ms_p99": None,
            "overruns": 0, "wall_time_s": None, "sim_time_s": 0.0, "duration_s": key.duration_s, "run_dir": str(run_dir)}


def record_crash(store: ResultStore, key: TrialKey, crash: JobCrash, run_dir: Path) -> dict:
    """Write a crashed trial's traceback (and a summary.json, if the trial wrote none) into its run folder and its record
    into the store; returns the record's summary."""
    summary = crash_summary(key, crash, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / TRACEBACK_NAME, crash.traceback or crash.message + "\n")
    if not (run_dir / "summary.json").is_file():
        write_summary(run_dir / "summary.json", summary)
    store.write(key, summary)
    return summary


def write_manifest(out: Path, plan: list[tuple[TrialKey, Task]], command: str = "") -> Path:
    """``out/batch.json``: the grid `coiler report` tabulates (the last `coiler trials` on the folder)."""
    doc = {"format": MANIFEST_FORMAT, "version": 1, "command": command, "coiler_version": coiler.__version__,
           "trials": [{"task": k.task, "controller": k.controller, "seed": k.seed, "key": k.key} for k, _ in plan]}
    return atomic_write_text(out / "batch.json", json.dumps(doc, indent=1) + "\n")


def _tally_text(tally: dict) -> str:
    return " ".join(f"{c} {ok}/{n}" for c, (ok, n) in tally.items())


def run_batch(tasks: list[str], controllers: list[str], seeds: list[int], out: Path, workers: int = 1,
              backend: str = "local", address: str | None = None, duration_s: float | None = None,
              command: str = "", progress: bool = True, models_dir: Path | None = None, retry_crashed: bool = False,
              stop: StopProtocol = HOLD) -> dict:
    """Run every (task, controller, seed) not yet finished in ``out``; write records and the table; return the table.

    Finished trials (valid records under ``out/records``, crashed ones included unless ``retry_crashed``) are reused; the
    others run on ``workers`` local processes or Ray, each record written as its trial finishes or crashes. The table
    files are (re)written at the end, also after an interrupt (then from what finished) before it propagates. Returns
    `build_table`'s dict plus ``trials_run``, ``trials_reused`` and ``trials_crashed_now`` (crashes of this run).
    """
    out = Path(out)
    check_writable_dir(out, "batch folder")
    crash_inject.from_env()  # a bad crash-injection spec (a test hook) fails here, not in every trial
    plan = plan_batch(tasks, controllers, seeds, duration_s, models_dir, stop)
    store = ResultStore(out)
    write_manifest(out, plan, command)

    def pending(key: TrialKey) -> bool:
        s = store.read(key.key)
        return s is None or (retry_crashed and bool(s.get("crashed")))

    todo = [(k, t) for k, t in plan if pending(k)]
    reused = len(plan) - len(todo)
    tally: dict = {c: [0, 0] for c in controllers}
    for k, _ in plan:
        s = store.read(k.key)
        if s is not None and not pending(k):
            tally[k.controller][0] += bool(s["success"])
            tally[k.controller][1] += 1
    runs_root = out.resolve() / "runs"  # absolute: Ray workers do not share our working directory
    models_dir = None if models_dir is None else Path(models_dir).resolve()  # absolute, as runs_root
    taken: set[Path] = set()
    jobs = []
    for k, t in todo:
        run_dir = batch_run_dir(runs_root, k.task, k.controller, k.seed, taken)
        taken.add(run_dir)
        jobs.append(TrialJob(t, k.controller, k.seed, k.duration_s, runs_root, k.key, models_dir, run_dir, stop))
    bar = tqdm(total=len(plan), initial=reused, desc="trials", unit="trial", file=sys.stderr, disable=not progress,
               dynamic_ncols=True, smoothing=0.1)
    bar.set_postfix_str(_tally_text(tally))
    if reused:
        bar.write(f"{out}: {reused} of {len(plan)} trials already finished, reusing their records", file=sys.stderr)
    ran = crashed = 0
    try:
        with Runner(workers, backend, address) as runner:
            for i, s in runner.run(run_trial_job, jobs, keep_going=True):
                key = todo[i][0]
                ran += 1
                tally[key.controller][1] += 1
                if isinstance(s, JobCrash):
                    s = record_crash(store, key, s, jobs[i].run_dir)
                    crashed += 1
                    bar.write(f"{key.task} {key.controller:20s} seed {key.seed}: CRASH {s['crash']['message']} "
                              f"(traceback in {s['crash']['traceback_file']})", file=sys.stderr)
                    bar.set_postfix_str(_tally_text(tally))
                    bar.update(1)
                    continue
                store.write(key, s)
                tally[key.controller][0] += bool(s["success"])
                t = "-" if s["task_time_s"] is None else f"{s['task_time_s']:.1f}s"
                bar.write(f"{s['task']} {s['controller']:20s} seed {s['seed']}: {'ok  ' if s['success'] else 'FAIL'} "
                          f"error {s['task_error_cm']:.2f} cm, time {t} ({s['reason']})", file=sys.stderr)
                bar.set_postfix_str(_tally_text(tally))
                bar.update(1)
    finally:
        bar.close()
        result = write_table(out)
    result.update({"trials_run": ran, "trials_reused": reused, "trials_crashed_now": crashed})
    return result


def build_table(out: Path) -> dict:
    """The table of the finished trials of the grid in ``out/batch.json`` (all records if there is none), in grid order."""
    out = Path(out)
    store = ResultStore(out)
    manifest = out / "batch.json"
    if manifest.is_file():
        try:
            doc = json.loads(manifest.read_text(encoding="utf-8"))
            planned = [(t["task"], t["controller"], int(t["seed"]), t["key"]) for t in doc["trials"]]
        except (ValueError, KeyError, TypeError) as err:
            raise DataError(f"{manifest}: not a batch manifest ({err})") from None
    elif store.records.is_dir():
        planned = []
        for key in store.keys():
            s = store.read(key)
            planned.append((s["task"], s["controller"], int(s["seed"]), key))
        planned.sort(key=lambda p: (p[0], p[1], p[2]))
    else:
        raise DataError(f"{out}: not a batch folder (no batch.json, no records/): expected the --out of `coiler trials`")
    rows: dict = {}
    trials: list[dict] = []
    for task, ctrl, _seed, key in planned:
        s = store.read(key)
        rows.setdefault(task, {}).setdefault(ctrl, [])
        if s is not None:
            rows[task][ctrl].append(s)
            trials.append({**{k: s.get(k) for k in TRIAL_FIELDS}, "crashed": bool(s.get("crashed"))})
    table = {task: {ctrl: aggregate(ss) for ctrl, ss in by_ctrl.items() if ss} for task, by_ctrl in rows.items()}
    table = {task: r for task, r in table.items() if r}
    crashes = [{k: t[k] for k in ("task", "controller", "seed", "reason", "run_dir")} for t in trials if t["crashed"]]
    return {"table": table, "trials": trials, "trials_finished": len(trials), "trials_planned": len(planned),
            "complete": len(trials) == len(planned), "trials_crashed": len(crashes), "crashes": crashes,
            "batch_dir": str(out)}


def write_table(out: Path) -> dict:
    """Rebuild ``table.json``, ``table.md`` and ``table.png`` in ``out`` from its finished records; returns the table."""
    result = build_table(out)
    atomic_write_text(Path(out) / "table.json", to_json(result) + "\n")
    atomic_write_text(Path(out) / "table.md", format_markdown(result))
    plot_table(result, Path(out) / "table.png")
    return result


def format_table(table: dict, crashes: list[dict] | None = None) -> str:
    """The batch as a text table like the paper's (one block per task), then one line per crashed trial."""
    lines = []
    for task, rows in table.items():
        lines.append(f"{task}:  {'method':22s} {'success':>8s} {'error cm (all / succ.)':>24s} {'time s':>8s} {'crashes':>8s}")
        for ctrl, r in rows.items():
            e_all = "-" if r["task_error_cm_mean"] is None else f"{r['task_error_cm_mean']:.3f}"
            e_ok = "-" if r["task_error_cm_mean_success"] is None else f"{r['task_error_cm_mean_success']:.3f}"
            t = "-" if r["task_time_s_mean"] is None else f"{r['task_time_s_mean']:.2f}"
            lines.append(f"{'':7s}{ctrl:22s} {r['success_rate']:>8s} {e_all + ' / ' + e_ok:>24s} {t:>8s} "
                         f"{r.get('crashes', 0):>8d}")
    for c in crashes or []:
        lines.append(f"CRASHED {c['task']} {c['controller']} seed {c['seed']}: {c['reason']} ({c['run_dir']})")
    return "\n".join(lines)


def format_markdown(result: dict) -> str:
    """The table as Markdown: one row per (task, controller), and how much of the grid is finished."""
    lines = [f"Trials finished: {result['trials_finished']} of {result['trials_planned']}", "",
             "| task | controller | successes | task error cm (all) | task error cm (successful) | task time s | crashes |",
             "|---|---|---|---|---|---|---|"]

    def f(v, nd):
        return "–" if v is None else f"{v:.{nd}f}"

    for task, rows in result["table"].items():
        for ctrl, r in rows.items():
            lines.append(f"| {task} | {ctrl} | {r['success_rate']} | {f(r['task_error_cm_mean'], 3)} | "
                         f"{f(r['task_error_cm_mean_success'], 3)} | {f(r['task_time_s_mean'], 2)} | {r.get('crashes', 0)} |")
    if result.get("crashes"):
        lines += ["", f"Crashed trials ({len(result['crashes'])}; counted as failures; traceback.txt in each run folder):", ""]
        lines += [f"- {c['task']} {c['controller']} seed {c['seed']}: {c['reason']} (`{c['run_dir']}`)" for c in result["crashes"]]
    return "\n".join(lines) + "\n"
