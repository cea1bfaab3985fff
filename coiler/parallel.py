"""Run independent jobs in this process, in a pool of local processes, or as Ray tasks; results as they finish.

Every worker runs with one compute thread (OpenMP/BLAS pools sized by environment variables set before torch or numpy
is imported in it, and ``torch.set_num_threads(1)`` in the job): N workers on N cores do not oversubscribe, and a job's
floating point does not depend on how many threads it had. Local workers are spawned (not forked: torch and PyBullet
state do not survive a fork) and ignore SIGINT; on an interrupt or an error the caller's ``with`` block ends them, and on
Linux they die with the parent process (also when it is SIGKILLed).
Ray is imported only for ``backend="ray"``.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from coiler.core.errors import ConfigError

THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                                "VECLIB_MAXIMUM_THREADS")}
BACKENDS = ("local", "ray")


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _die_with_parent(parent_pid: int) -> None:
    """Linux: have the kernel end this worker when the batch process dies (also by SIGKILL), not finish a trial nobody
    will record. Elsewhere a worker left behind ends after its current job."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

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


class Runner:
    """``with Runner(workers, backend, address) as r: for i, result in r.run(fn, jobs): ...``

    ``fn`` must be a module-level function (it is pickled by reference) and ``jobs`` picklable. ``run`` yields
    (index into jobs, result) in completion order; an exception in a job is raised here, after which the context
    manager's exit ends the other jobs.
    """

    def __init__(self, workers: int = 1, backend: str = "local", address: str | None = None) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"--backend: expected one of {', '.join(BACKENDS)}, got '{backend}'")
        if workers < 1:
            raise ConfigError(f"--workers: expected a positive number of workers, got {workers}")
        if address is not None and backend != "ray":
            raise ConfigError("--address: only with --backend ray")
        self.workers, self.backend, self.address = workers, backend, address
        self._pool = None
        self._ray = None
        self._pending: list = []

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
        elif self.workers > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_init_local_worker, initargs=(os.getpid(),))
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            processes = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=exc[0] is None, cancel_futures=True)
            if exc[0] is not None:
                for p in processes:  # a running job is not cancellable: end its process
                    if p.is_alive():
                        p.terminate()
                for p in processes:
                    p.join(timeout=10)
            self._pool = None
        if self._ray is not None:
            for ref in self._pending:
                try:
                    self._ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - best effort on the way out
                    pass
            self._ray.shutdown()
            self._ray = None

    def run(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if not jobs:
            return
        if self._ray is not None:
            yield from self._run_ray(fn, jobs)
        elif self._pool is not None:
            from concurrent.futures import as_completed

            futures = {self._pool.submit(_call, fn, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        else:
            for i, job in enumerate(jobs):
                yield i, fn(job)

    def _run_ray(self, fn, jobs) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(_call)
        refs = {remote.remote(fn, job): i for i, job in enumerate(jobs)}
        self._pending = list(refs)
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            i = refs.pop(done[0])
            self._pending = list(refs)
            yield i, ray.get(done[0])
