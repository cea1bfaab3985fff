"""The garbage collector kept out of the ticks (`coiler.hot_path.TickGc`): issue 25's perceive stall.

The stall was a full (generation-2) collection of the whole process heap — every object torch, CasADi, SciPy, OpenCV,
PyBullet and the controller hold, ~2·10⁵ — inside one tick of every `coiler run --task case1 --seed 0` (≈110 ms
against a 3 ms perceive median). A collection's cost is the number of objects it traverses, which is deterministic
for a seeded run, so the tests count that work instead of timing it.
"""

import gc
import weakref
from pathlib import Path

from coiler.hot_path import TickGc, one_compute_thread


class _Node:
    def __init__(self):
        self.me = self  # a reference cycle: only the cyclic collector frees it


def test_tick_gc_freezes_the_heap_keeps_the_collector_off_and_collects_between_ticks():
    enabled = gc.isenabled()
    old = _Node()
    old_ref = weakref.ref(old)
    del old
    guard = TickGc()
    guard.start()
    try:
        assert old_ref() is None  # the set-up's garbage is collected once, before the freeze
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        young = [weakref.ref(_Node()) for _ in range(5000)]  # far past the automatic collector's threshold (700)
        assert all(r() is not None for r in young)  # no collection ran "inside the tick"
        assert guard.between_ticks() >= 0.0
        assert all(r() is None for r in young)  # the explicit one between ticks frees them
    finally:
        guard.stop()
    assert gc.isenabled() == enabled and gc.get_freeze_count() == 0
    guard.stop()  # stopping twice is harmless


def test_one_compute_thread_pins_torch_and_opencv():
    import cv2
    import torch

    threads = (torch.get_num_threads(), cv2.getNumThreads())
    try:
        pinned = one_compute_thread()
        assert pinned["torch"] and pinned["opencv"]
        assert torch.get_num_threads() == 1 and cv2.getNumThreads() <= 1
    finally:
        torch.set_num_threads(threads[0])
        cv2.setNumThreads(threads[1])


def test_seeded_trial_collects_only_its_own_objects_and_never_inside_perceive_or_control(tmp_path):
    """case1, seed 0, 7 s (the issue's stall fell in tick 28, in tick 62/63 on the code of this test's writing): every
    collection during the loop traverses only what the trial allocated — a small fraction of the set-up's heap, which
    a full collection inside a tick traversed before — none runs inside the sensor's or the controller's step, and the
    objects alive grow by no more than the loop's per-tick record. The sensor searches the whole image only in the
    first tick (then around the track), so no later tick takes its expensive path either."""
    from coiler.tasks import load_task
    from coiler.trial import TrialOptions, run_trial

    ticks = 70
    state = {"in_step": None, "steps": 0, "recording": False, "heap": 0}
    inside: list[tuple[str, int]] = []
    traversed: list[int] = []
    searched_px: list[int] = []  # the sensor's other expensive path: a search of the whole image (no track to follow)

    class Marked:
        """Forwards to the wrapped sensor / controller and marks its ``step`` (the tick's perceive / control)."""

        def __init__(self, inner, name):
            self._inner, self._name = inner, name

        def __getattr__(self, attr):
            return getattr(self._inner, attr)

        def step(self, *args):
            if self._name == "perceive":
                state["steps"] += 1
                if state["steps"] == 1:  # the first tick: from here on every collection is the loop's
                    state["heap"] = gc.get_freeze_count() + len(gc.get_objects())
                    state["recording"] = True
            state["in_step"] = self._name
            try:
                return self._inner.step(*args)
            finally:
                state["in_step"] = None
                if self._name == "perceive":
                    searched_px.append(self._inner.last_search_px)
                if self._name == "control" and state["steps"] == ticks:
                    state["recording"] = False  # the run's end (summary, plots) is not the loop's

    def wrap(rig, sensor, controller, seed):
        return rig, Marked(sensor, "perceive"), Marked(controller, "control")

    def watch(phase, info):
        if phase != "start" or not state["recording"]:
            return
        if state["in_step"] is not None:
            inside.append((state["in_step"], info["generation"]))
        traversed.append(sum(len(gc.get_objects(g)) for g in range(info["generation"] + 1)))

    gc.callbacks.append(watch)
    try:
        summary = run_trial(load_task("case1"), TrialOptions(seed=0, duration_s=ticks / 10, runs_root=Path(tmp_path), wrap=wrap))
    finally:
        gc.callbacks.remove(watch)
    assert summary["ticks"] == ticks and state["steps"] == ticks
    assert inside == []
    full = 640 * 480
    assert searched_px[0] == full and max(searched_px[1:]) < 0.5 * full  # the whole image only to start the track
    assert state["heap"] > 50_000  # the set-up's heap: what a full collection inside a tick traversed
    assert len(traversed) >= ticks - 1  # one collection after each tick (the last one's is after the recording)
    assert max(traversed) < 0.05 * state["heap"]
    # no allocation growth in the hot path: what stays alive from tick to tick is the loop's record of each tick (a
    # TickRecord and its events list: 2 tracked objects, measured), nothing the sensor or the controller accumulates
    assert traversed[-1] - traversed[0] <= 3 * (len(traversed) - 1)
