"""Long runs in one process: what the process holds between trials, and whether it grows.

`sample_process` reads this process's resident memory and threads (``/proc/self/status``: VmRSS, Threads), its open
file descriptors (``/proc/self/fd``), its PyBullet clients (`pybullet_clients`) and its CPU time (`time.process_time`,
every thread). Linux only (``/proc``); elsewhere the /proc figures are None.

`run_sequence` runs a sequence of trials (any callables) in this process and samples the process after each, so
`soak_figures` can compare the process after a baseline trial (default 20: past the first trials' one-off loading of
models, caches and imports) with the process after the last. `run_soak_job` is the worker job of `coiler bench soak`:
a planned mix of real trials (`SoakJob`) run back to back in one worker process; `repeats_differing` checks that a
trial run again later in the same process gives the same figures (no state carried from one trial to the next).
"""

from __future__ import annotations

import gc
import hashlib
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from coiler.report import to_json
from coiler.result_store import figures
from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial

PYBULLET_CLIENT_IDS = 1024  # PyBullet's client table (MAX_PHYSICS_CLIENTS): ids are slots 0..1023, the first free reused
WALL_WINDOW = 10  # trials averaged for the first and the last trial wall / CPU time


@dataclass(frozen=True)
class ProcessSample:
    """This process after one trial: resident memory (bytes), open file descriptors, threads, PyBullet clients, the
    process's CPU seconds so far and the trial's own wall and CPU seconds."""

    trial: int
    rss_bytes: int | None
    fds: int | None
    threads: int | None
    pybullet_clients: int
    cpu_s: float
    trial_wall_s: float = 0.0
    trial_cpu_s: float = 0.0
    thread_names: tuple[str, ...] = ()


def _status_fields() -> dict[str, str]:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            return dict(line.split(":", 1) for line in fh if ":" in line)
    except OSError:
        return {}


def pybullet_clients() -> int:
    """PyBullet clients this process has connected and not disconnected (0 when pybullet was never imported).

    pybullet has no call that counts them; every slot of its client table is probed with ``getConnectionInfo``.
    """
    p = sys.modules.get("pybullet")
    if p is None:
        return 0
    return sum(bool(p.getConnectionInfo(physicsClientId=i)["isConnected"]) for i in range(PYBULLET_CLIENT_IDS))


def sample_process(trial: int = 0, trial_wall_s: float = 0.0, trial_cpu_s: float = 0.0) -> ProcessSample:
    """This process now (after a full garbage collection, so that garbage awaiting collection is not counted)."""

    gc.collect()
    status = _status_fields()
    rss = int(status["VmRSS"].split()[0]) * 1024 if "VmRSS" in status else None  # "123456 kB"
    threads = int(status["Threads"]) if "Threads" in status else None
    try:
        fds = len(os.listdir("/proc/self/fd")) - 1  # less the descriptor listdir itself opened
    except OSError:
        fds = None
    return ProcessSample(trial, rss, fds, threads, pybullet_clients(), time.process_time(), trial_wall_s, trial_cpu_s,
                         tuple(sorted(t.name for t in threading.enumerate())))


def run_sequence(trials: Sequence[Callable[[], object]], progress: Callable[[ProcessSample], None] | None = None
                 ) -> list[ProcessSample]:
    """Run ``trials`` one after another in this process; the sample before the first (trial 0) and after each."""
    samples = [sample_process(0)]
    for i, trial in enumerate(trials, start=1):
        t0, c0 = time.perf_counter(), time.process_time()
        trial()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        samples.append(sample_process(i, wall, cpu))
        if progress is not None:
            progress(samples[-1])
    return samples


def _diff(a: int | None, b: int | None) -> int | None:
    return None if a is None or b is None else b - a


def _window_mean(samples: Sequence[ProcessSample], last: int, key: str, window: int) -> float:
    vals = [getattr(s, key) for s in samples if last - window < s.trial <= last]
    return sum(vals) / len(vals)


def soak_figures(samples: Sequence[ProcessSample], baseline: int = 20, window: int = WALL_WINDOW) -> dict:
    """The growth from the sample after trial ``baseline`` to the one after the last trial.

    ``rss_growth_ratio``: resident memory last / baseline; ``rss_growth_ratio_window_max``: the highest resident memory
    of the last ``window`` trials over the highest of the ``window`` up to the baseline (after one kind of trial the
    allocator may keep freed heap that the next kind reuses: single samples flicker by a few % where the high-water
    mark of a window holding every kind does not); ``fd_growth``, ``thread_growth``: open descriptors and threads
    last − baseline; ``clients_open``: PyBullet clients open after the last trial; ``wall_s_ratio_last_first`` and
    ``cpu_s_ratio_last_first``: the mean trial wall (CPU) time of the last ``window`` trials over that of the ``window``
    trials up to the baseline (the same trial mix when the trials between them are whole cycles of the mix).
    """
    by_trial = {s.trial: s for s in samples}
    last = max(by_trial)
    if not 0 < baseline < last:
        raise ValueError(f"soak: baseline trial {baseline} must be after the first and before the last ({last})")
    b, e = by_trial[baseline], by_trial[last]
    w = max(1, min(window, baseline, last - baseline))
    wall_first, wall_last = _window_mean(samples, baseline, "trial_wall_s", w), _window_mean(samples, last, "trial_wall_s", w)
    cpu_first, cpu_last = _window_mean(samples, baseline, "trial_cpu_s", w), _window_mean(samples, last, "trial_cpu_s", w)
    rss_first = max((s.rss_bytes or 0 for s in samples if baseline - w < s.trial <= baseline), default=0)
    rss_last = max((s.rss_bytes or 0 for s in samples if last - w < s.trial <= last), default=0)
    new_threads = sorted(set(e.thread_names) - set(b.thread_names))
    return {
        "trials": last, "baseline_trial": baseline, "window_trials": w,
        "rss_mb_at_start": None if samples[0].rss_bytes is None else round(samples[0].rss_bytes / 2**20, 1),
        "rss_mb_at_baseline": None if b.rss_bytes is None else round(b.rss_bytes / 2**20, 1),
        "rss_mb_at_end": None if e.rss_bytes is None else round(e.rss_bytes / 2**20, 1),
        "rss_growth_ratio": None if not (b.rss_bytes and e.rss_bytes) else round(e.rss_bytes / b.rss_bytes, 4),
        "rss_growth_ratio_window_max": round(rss_last / rss_first, 4) if rss_first and rss_last else None,
        "fds_at_baseline": b.fds, "fds_at_end": e.fds, "fd_growth": _diff(b.fds, e.fds),
        "threads_at_baseline": b.threads, "threads_at_end": e.threads, "thread_growth": _diff(b.threads, e.threads),
        "new_thread_names": new_threads,
        "clients_open_at_baseline": b.pybullet_clients, "clients_open": e.pybullet_clients,
        "trial_wall_s_first": round(wall_first, 3), "trial_wall_s_last": round(wall_last, 3),
        "wall_s_ratio_last_first": round(wall_last / wall_first, 3) if wall_first > 0 else None,
        "trial_cpu_s_first": round(cpu_first, 3), "trial_cpu_s_last": round(cpu_last, 3),
        "cpu_s_ratio_last_first": round(cpu_last / cpu_first, 3) if cpu_first > 0 else None,
    }


@dataclass(frozen=True)
class SoakTrial:
    """One trial of a soak: task name, controller name, seed."""

    task: str
    controller: str
    seed: int


def plan_soak(tasks: Sequence[str], controllers: Sequence[str], trials: int, seeds: int, seed0: int = 0) -> list[SoakTrial]:
    """``trials`` trials cycling over every (task, controller) pair; the seed (``seed0`` + 0..``seeds``-1) advances
    after each full cycle, so the sequence repeats itself every pairs × seeds trials."""
    pairs = [(t, c) for t in tasks for c in controllers]
    return [SoakTrial(*pairs[i % len(pairs)], seed0 + (i // len(pairs)) % seeds) for i in range(trials)]


@dataclass(frozen=True)
class SoakJob:
    """A worker's soak: its trials (run back to back in the worker's one process), their simulated duration, where
    their run folders go, and the worker's index (for its progress lines)."""

    trials: tuple[SoakTrial, ...]
    duration_s: float
    runs_root: Path
    worker: int = 0


def figures_digest(summary: dict) -> str:
    """sha256 of a trial summary's figures (`coiler.result_store.figures`: without its timing fields and run folder)."""

    return hashlib.sha256(to_json(figures(summary)).encode()).hexdigest()


def repeats_differing(outcomes: Sequence[dict]) -> tuple[int, list[int]]:
    """(trials that repeat an earlier one, the 1-based indices of those whose figures differ from its first run): the
    same task, controller and seed run again later in one process must give the same trial."""
    first: dict[tuple, str] = {}
    compared, differing = 0, []
    for i, o in enumerate(outcomes, start=1):
        key = (o["task"], o["controller"], o["seed"])
        if key in first:
            compared += 1
            if o["figures_sha256"] != first[key]:
                differing.append(i)
        else:
            first[key] = o["figures_sha256"]
    return compared, differing


def run_soak_job(job: SoakJob) -> dict:
    """Run the job's trials in this process; every sample (as dicts) and each trial's success."""

    tasks = {name: load_task(name) for name in {t.task for t in job.trials}}
    outcomes: list[dict] = []

    def trial_fn(t: SoakTrial) -> Callable[[], object]:
        def run() -> None:
            s = run_trial(tasks[t.task], TrialOptions(controller=t.controller, seed=t.seed, duration_s=job.duration_s,
                                                      runs_root=job.runs_root, command="coiler bench soak"))
            outcomes.append({"task": t.task, "controller": t.controller, "seed": t.seed, "ticks": s["ticks"],
                             "task_error_cm": s["task_error_cm"], "figures_sha256": figures_digest(s)})
        return run

    def progress(s: ProcessSample) -> None:
        t = job.trials[s.trial - 1]
        print(f"bench soak: worker {job.worker} trial {s.trial}/{len(job.trials)} {t.task} {t.controller} seed {t.seed}: "
              f"{s.trial_wall_s:.1f} s ({s.trial_cpu_s:.1f} s CPU), rss {(s.rss_bytes or 0) / 2**20:.0f} MB, fds {s.fds}, "
              f"threads {s.threads}, pybullet clients {s.pybullet_clients}", file=sys.stderr, flush=True)

    samples = run_sequence([trial_fn(t) for t in job.trials], progress)
    return {"worker": job.worker, "pid": os.getpid(), "samples": [asdict(s) for s in samples], "outcomes": outcomes}
