"""Run independent jobs in this process, in a pool of local processes, or as Ray tasks; results as they finish.

Every worker runs with one compute thread (OpenMP/BLAS pools sized by environment variables set before torch or numpy
is imported in it, and ``torch.set_num_threads(1)`` in the job): N workers on N cores do not oversubscribe, and a job's
floating point does not depend on how many threads it had. Local workers are spawned (not forked: torch and PyBullet
state do not survive a fork) and ignore SIGINT; on an interrupt or an error the caller's ``with`` block ends them, and on
Linux they die with the parent process (also when it is SIGKILLed).

A job that raises, or whose worker process dies (SIGKILL, the kernel's out-of-memory killer, a native crash), is a
`JobCrash`. By default ``run`` raises it (the job's own exception where it could be sent back); with
``keep_going=True`` it is yielded in the job's place and the other jobs go on: the local pool hands each worker one job
at a time, so a dead worker held exactly one job (that one is the crash; jobs on the other workers are not disturbed),
and a fresh worker takes its place. Ray reports a dead worker per task the same way (``max_retries=0``).
Ray is imported only for ``backend="ray"``.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any

from coiler.core.errors import ConfigError

THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                                "VECLIB_MAXIMUM_THREADS")}
BACKENDS = ("local", "ray")
MESSAGE_CHARS = 300  # a crash's one-line message is cut to this length
STOP_EXIT_CODES = (-signal.SIGTERM, -signal.SIGINT, -signal.SIGHUP)  # a worker's exit code when a stop signal ended it
STOP_GRACE_S = 1.0


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def one_line(text: str) -> str:
    """The first non-blank line of ``text``, at most `MESSAGE_CHARS` characters."""
    line = next((s.strip() for s in str(text).splitlines() if s.strip()), "")
    return line if len(line) <= MESSAGE_CHARS else line[:MESSAGE_CHARS - 3] + "..."


@dataclass(frozen=True)
class JobCrash:
    """A job that did not return. ``kind``: "exception" (it raised: ``error_type`` and ``traceback`` say what and where)
    or "worker_died" (its process ended: ``exit_signal`` or ``exit_code``, ``pid``). ``message`` is one line."""

    kind: str
    message: str
    traceback: str = ""
    error_type: str | None = None
    exit_code: int | None = None
    exit_signal: str | None = None
    pid: int | None = None


class JobCrashed(RuntimeError):
    """Raised by `Runner.run` (without ``keep_going``) for a job whose exception could not be sent back or whose worker
    died; ``crash`` is the `JobCrash`."""

    def __init__(self, crash: JobCrash) -> None:
        self.crash = crash
        super().__init__(crash.message)


def exception_crash(err: BaseException, tb: str | None = None) -> JobCrash:
    """The `JobCrash` of an exception (``tb``: its formatted traceback, default the one being handled)."""
    return JobCrash("exception", one_line(f"{type(err).__name__}: {err}"), tb if tb is not None else traceback.format_exc(),
                    error_type=type(err).__name__)


def death_crash(exit_code: int | None, pid: int | None) -> JobCrash:
    """The `JobCrash` of a worker process that ended while it held a job (``exit_code``: negative = killed by that signal)."""
    if exit_code is not None and exit_code < 0:
        try:
            sig = signal.Signals(-exit_code).name
        except ValueError:
            sig = f"signal {-exit_code}"
        hint = " (the out-of-memory killer or a kill from outside)" if sig == "SIGKILL" else ""
        msg = f"worker process killed by {sig}{hint}"
        return JobCrash("worker_died", msg, f"{msg}: pid {pid}; no Python traceback (the process was killed)\n",
                        exit_code=exit_code, exit_signal=sig, pid=pid)
    msg = f"worker process exited with code {exit_code} during the job"
    return JobCrash("worker_died", msg, f"{msg}: pid {pid}\n", exit_code=exit_code, pid=pid)


def _die_with_parent(parent_pid: int) -> None:
    """Linux: have the kernel end this worker when the batch process dies (also by SIGKILL), not finish a trial nobody
    will record. Elsewhere a worker left behind ends after its current job."""
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # the parent died before the call above
        os._exit(1)


def _init_local_worker(parent_pid: int) -> None:
    os.environ.update(THREAD_ENV)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and ends the workers
    _die_with_parent(parent_pid)


def _call(fn: Callable[[Any], Any], job: Any) -> Any:
    os.environ.update(THREAD_ENV)
    return fn(job)


def _worker_main(conn, parent_pid: int) -> None:
    """A local worker: receive (index, fn, job), send back ("ok", index, result) or ("crash", index, JobCrash, exception
    or None); None or a closed pipe ends it."""
    _init_local_worker(parent_pid)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        i, fn, job = msg
        try:
            reply = ("ok", i, _call(fn, job))
        except Exception as err:  # noqa: BLE001 - a job's exception is its result, sent to the parent
            reply = ("crash", i, exception_crash(err), err)
        try:
            conn.send(reply)
        except Exception as err:  # noqa: BLE001 - the result or the exception does not pickle
            crash = reply[2] if reply[0] == "crash" else exception_crash(err)
            conn.send(("crash", i, crash, None))


class _Worker:
    """One spawned worker process, its pipe, and the job it holds."""

    def __init__(self, ctx) -> None:
        self.conn, child = ctx.Pipe()
        # not a daemon: a trial may start processes of its own (--adapt online's training worker)
        self.process = ctx.Process(target=_worker_main, args=(child, os.getpid()), daemon=False)
        self.process.start()
        child.close()
        self.job: int | None = None

    def give(self, i: int, fn, job) -> None:
        self.job = i
        self.conn.send((i, fn, job))

    def stop(self, wait_s: float) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.process.join(timeout=wait_s)
        self.end()

    def end(self) -> None:
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=10)
        self.conn.close()


class Runner:
    """``with Runner(workers, backend, address) as r: for i, result in r.run(fn, jobs): ...``

    ``fn`` must be a module-level function (it is pickled by reference) and ``jobs`` picklable. ``run`` yields
    (index into jobs, result) in completion order. A job that raises or whose worker dies: without ``keep_going`` its
    exception (or `JobCrashed`) is raised here, after which the context manager's exit ends the other jobs; with
    ``keep_going`` its result is a `JobCrash` and the rest run on. Interrupts (KeyboardInterrupt, SIGTERM as
    `coiler.interrupts.Interrupted`) are never a crash: they end the run. ``spawn=True``: local jobs run in spawned
    worker processes even with one worker (a measurement of a fresh worker process, `coiler bench soak`).
    """

    def __init__(self, workers: int = 1, backend: str = "local", address: str | None = None, spawn: bool = False) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"--backend: expected one of {', '.join(BACKENDS)}, got '{backend}'")
        if workers < 1:
            raise ConfigError(f"--workers: expected a positive number of workers, got {workers}")
        if address is not None and backend != "ray":
            raise ConfigError("--address: only with --backend ray")
        self.workers, self.backend, self.address = workers, backend, address
        self.spawn = spawn  # local: jobs run in worker processes even with one worker (not in this process)
        self._ctx = None
        self._live: list[_Worker] = []
        self._ray = None
        self._pending: list = []
        self.workers_replaced = 0  # local pool: workers that died holding a job and were replaced

    def __enter__(self) -> Runner:
        if self.backend == "ray":
            try:
                import ray
            except ImportError:
                raise ConfigError("--backend ray: ray is not installed (pip install 'coiler[ray]')") from None
            self._ray = ray
            kwargs: dict = {"runtime_env": {"env_vars": dict(THREAD_ENV)}, "log_to_driver": False}
            if self.address:
                kwargs["address"] = self.address
            else:
                kwargs.update(num_cpus=self.workers, include_dashboard=False)
            try:
                ray.init(**kwargs)
            except (ConnectionError, ValueError, RuntimeError) as err:
                raise ConfigError(f"--backend ray: cannot start or reach a Ray cluster "
                                  f"({'address ' + self.address if self.address else 'local'}): {str(err).splitlines()[0]}") from None
        elif self.workers > 1 or self.spawn:
            self._ctx = multiprocessing.get_context("spawn")
        return self

    def __exit__(self, *exc) -> None:
        live, self._live = self._live, []
        for w in live:
            if exc[0] is None:
                w.stop(wait_s=30)
            else:  # a running job is not cancellable: end its process
                w.end()
        self._ctx = None
        if self._ray is not None:
            for ref in self._pending:
                try:
                    self._ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass
            self._ray.shutdown()
            self._ray = None

    def run(self, fn: Callable[[Any], Any], jobs: Sequence[Any], keep_going: bool = False) -> Iterator[tuple[int, Any]]:
        if not jobs:
            return
        if self._ray is not None:
            yield from self._run_ray(fn, jobs, keep_going)
        elif self._ctx is not None:
            yield from self._run_pool(fn, jobs, keep_going)
        else:
            for i, job in enumerate(jobs):
                try:
                    result = fn(job)
                except Exception as err:
                    if not keep_going:
                        raise
                    result = exception_crash(err)
                yield i, result

    def _run_pool(self, fn, jobs, keep_going: bool) -> Iterator[tuple[int, Any]]:
        todo = deque(range(len(jobs)))
        while len(self._live) < min(self.workers, len(jobs)):
            self._live.append(_Worker(self._ctx))
        idle = list(self._live)
        lost_idle = 0
        while todo or any(w.job is not None for w in self._live):
            while todo and idle:
                i, w = todo.popleft(), idle.pop()
                try:
                    w.give(i, fn, jobs[i])
                except OSError:  # the worker ended while idle: job i never reached it, so it goes back to the queue
                    todo.appendleft(i)
                    lost_idle += 1
                    if lost_idle > 2 * self.workers + 2:
                        raise RuntimeError("local workers end before taking a job (cannot start a worker process?)") from None
                    w.job = None
                    w.end()
                    self._live.remove(w)
                    fresh = _Worker(self._ctx)
                    self._live.append(fresh)
                    idle.append(fresh)
            busy = [w for w in self._live if w.job is not None]
            ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
            for w in busy:
                if w.conn not in ready and w.process.sentinel not in ready:
                    continue
                i, w.job = w.job, None
                reply = None
                try:
                    if w.conn.poll():  # a reply sent before the process ended still counts
                        reply = w.conn.recv()
                except (EOFError, OSError):
                    reply = None
                if reply is None:  # the process ended holding job i: record it, start a fresh worker
                    w.process.join(timeout=10)
                    if w.process.exitcode in STOP_EXIT_CODES:
                        # a worker ended by SIGTERM/SIGINT/SIGHUP may be part of a stop of the whole job (a scheduler
                        # signalling the process group): give this process's own copy a moment to arrive and end the
                        # run as an interrupt (the job reruns on resume) rather than as a crash row
                        time.sleep(STOP_GRACE_S)
                    crash = death_crash(w.process.exitcode, w.process.pid)
                    w.end()
                    self._live.remove(w)
                    self.workers_replaced += 1
                    if todo:
                        fresh = _Worker(self._ctx)
                        self._live.append(fresh)
                        idle.append(fresh)
                    if not keep_going:
                        raise JobCrashed(crash)
                    yield i, crash
                    continue
                kind, _, value, *rest = reply
                idle.append(w)
                if kind == "crash" and not keep_going:
                    err = rest[0] if rest else None
                    raise err if isinstance(err, BaseException) else JobCrashed(value)
                yield i, value

    def _run_ray(self, fn, jobs, keep_going: bool) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_call)
        refs = {remote.remote(fn, job): i for i, job in enumerate(jobs)}
        self._pending = list(refs)
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            i = refs.pop(done[0])
            self._pending = list(refs)
            try:
                result = ray.get(done[0])
            except Exception as err:
                if not keep_going:
                    raise
                result = ray_crash(err)
            yield i, result


def ray_crash(err: BaseException) -> JobCrash:
    """The `JobCrash` of a failed Ray task: the task's own exception (RayTaskError.cause, its traceback in the error's
    text), or a dead worker (WorkerCrashedError, OutOfMemoryError, ...: any Ray error without a cause)."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, BaseException):
        return JobCrash("exception", one_line(f"{type(cause).__name__}: {cause}"), str(err), error_type=type(cause).__name__)
    name = type(err).__name__
    msg = one_line(f"worker process died ({name}: {err})")
    return JobCrash("worker_died", msg, f"{msg}\n{err}\n")
