"""Keeping a tick's work bounded: the garbage collector out of the ticks, one compute thread per process.

The garbage collector: CPython's cyclic collector runs whenever allocations pass a threshold, inside whatever code
is allocating, and a full (generation-2) collection traverses every tracked object of the process. Once torch,
CasADi, SciPy, OpenCV and PyBullet are loaded and a controller is built that is about 2·10⁵ objects and 100-250 ms,
all of it spent inside one tick: the single perceive stall of `coiler run --task case1 --seed 0` (issue 25: tick 28,
≈110 ms; the tick depends on the allocation history, so on the code version). `TickGc` collects once and freezes
the set-up's heap when the loop starts (`gc.freeze`: those objects are never traversed again), turns the automatic
collector off while the loop runs and collects explicitly between ticks, outside their timed work; that collection
only traverses what the trial allocated and still holds (its tick records), a fraction of a millisecond. At the end
the heap is unfrozen and the collector's state restored, so a process running many trials collects as before.

Threads: `one_compute_thread` pins torch's intra-op pool, OpenCV's pool and OpenBLAS to one thread (``--realtime``):
on a 2-core machine a second pool thread competes with the loop itself (and OpenBLAS's idle threads spin).
"""

from __future__ import annotations

import ctypes
import gc
import time
from pathlib import Path

import cv2
import numpy


class TickGc:
    """The collector kept out of ticks: ``start()`` before the first tick, ``between_ticks()`` after each tick's
    timed work (returns its ms), ``stop()`` after the last (also on an exception); a second start or stop does nothing."""

    def __init__(self) -> None:
        self._was_enabled: bool | None = None

    @property
    def active(self) -> bool:
        return self._was_enabled is not None

    def start(self) -> None:
        if self.active:
            return
        self._was_enabled = gc.isenabled()
        gc.disable()
        gc.collect()
        gc.freeze()  # the set-up's objects: permanent for the run, never traversed by a collection

    def between_ticks(self) -> float:
        """Collect what the last ticks left (only objects allocated since `start`); the time it took, ms."""
        if not self.active:
            return 0.0
        t0 = time.perf_counter()
        gc.collect()
        return (time.perf_counter() - t0) * 1e3

    def stop(self) -> None:
        if not self.active:
            return
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
        self._was_enabled = None


def _openblas_libraries() -> list[ctypes.CDLL]:
    """The OpenBLAS builds that numpy's and SciPy's wheels bundle (``numpy.libs``, ``scipy.libs`` beside them);
    opening an already loaded library returns the loaded one."""
    site = Path(numpy.__file__).resolve().parent.parent
    libs = []
    for so in sorted([*site.glob("numpy.libs/*openblas*.so*"), *site.glob("scipy.libs/*openblas*.so*")]):
        try:
            libs.append(ctypes.CDLL(str(so)))
        except OSError:
            continue
    return libs


_SET_THREADS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads")


def one_compute_thread() -> dict[str, bool]:
    """Pin torch (intra-op), OpenCV and OpenBLAS to one thread each in this process; which of them were pinned.

    The loop's own numbers do not depend on it (its matrices are far below OpenBLAS's threading threshold; torch is
    already set to one thread by every trial); what changes is that no pool thread competes with the loop for a core.
    """
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    pinned = {"torch": torch.get_num_threads() == 1, "opencv": cv2.getNumThreads() <= 1, "openblas": False}
    for lib in _openblas_libraries():
        for name in _SET_THREADS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(1)
                pinned["openblas"] = True
                break
    return pinned
