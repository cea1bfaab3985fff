"""`coiler bench soak`: the process figures catch each kind of leak (fake trials that leak a descriptor, a thread, memory
or a PyBullet client on purpose) and report no growth for a clean sequence; the time ratios against hand-made samples;
the plan's cycle; the JSON contract on three tiny real trials (bad input: tests/test_bad_input.py)."""

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pybullet as p
import pytest

from coiler.soak import ProcessSample, plan_soak, pybullet_clients, repeats_differing, run_sequence, sample_process, soak_figures

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the soak figures read /proc (Linux)")

TRIALS, BASELINE = 6, 2


class Leaks:
    """What fake trials keep (and a way to let it all go at the end of a test)."""

    def __init__(self) -> None:
        self.files, self.clients, self.memory = [], [], []
        self.stop = threading.Event()
        self.threads: list[threading.Thread] = []

    def release(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=10)
        for f in self.files:
            f.close()
        for c in self.clients:
            p.disconnect(c)
        self.memory.clear()


@pytest.fixture
def leaks():
    kept = Leaks()
    yield kept
    kept.release()


def _work(n_bytes: int) -> int:
    """A trial's transient work: memory written, a file, a thread and a PyBullet client, all let go."""
    buf = np.ones(n_bytes, np.uint8)
    with open(os.devnull, "rb") as fh:
        fh.read(1)
    t = threading.Thread(target=lambda: None)
    t.start()
    t.join()
    c = p.connect(p.DIRECT)
    p.disconnect(c)
    return int(buf[-1])


def _trials(kind: str, kept: Leaks, n_bytes: int) -> list:
    def trial() -> None:
        _work(1 << 20)
        if kind == "fd":
            kept.files.append(open(os.devnull, "rb"))  # noqa: SIM115 - the leak under test
        elif kind == "thread":
            t = threading.Thread(target=kept.stop.wait, name=f"leaked-{len(kept.threads)}", daemon=True)
            t.start()
            kept.threads.append(t)
        elif kind == "memory":
            kept.memory.append(np.ones(n_bytes, np.uint8))  # written: resident
        elif kind == "client":
            kept.clients.append(p.connect(p.DIRECT))

    return [trial] * TRIALS


def test_a_clean_sequence_shows_no_growth(leaks):
    n_bytes = sample_process().rss_bytes // 10
    f = soak_figures(run_sequence(_trials("clean", leaks, n_bytes)), BASELINE)
    assert (f["fd_growth"], f["thread_growth"], f["clients_open"], f["new_thread_names"]) == (0, 0, 0, [])
    assert f["rss_growth_ratio"] < 1.05
    assert f["trials"] == TRIALS and f["baseline_trial"] == BASELINE


@pytest.mark.parametrize("kind", ["fd", "thread", "memory", "client"])
def test_each_leak_is_caught_and_only_it(kind, leaks):
    n_bytes = sample_process().rss_bytes // 10  # 10 % of the process per trial: 40 % between trial 2 and trial 6
    clients0 = pybullet_clients()
    f = soak_figures(run_sequence(_trials(kind, leaks, n_bytes)), BASELINE)
    after_baseline = TRIALS - BASELINE
    assert f["fd_growth"] == (after_baseline if kind == "fd" else 0)
    assert f["thread_growth"] == (after_baseline if kind == "thread" else 0)
    assert f["clients_open"] - clients0 == (TRIALS if kind == "client" else 0)
    if kind == "memory":
        assert f["rss_growth_ratio"] > 1.2
    elif kind != "client":  # a leaked PyBullet client holds memory of its own
        assert f["rss_growth_ratio"] < 1.05
    if kind == "thread":
        assert f["new_thread_names"] == [f"leaked-{i}" for i in range(BASELINE, TRIALS)]


def test_pybullet_clients_counts_connections_and_disconnections():
    before = pybullet_clients()
    ids = [p.connect(p.DIRECT) for _ in range(3)]
    try:
        assert pybullet_clients() == before + 3
        p.disconnect(ids[1])
        assert pybullet_clients() == before + 2
    finally:
        for c in ids:
            if p.isConnected(c):
                p.disconnect(c)
    assert pybullet_clients() == before


def _sample(trial: int, wall: float, cpu: float, rss: int = 100, fds: int = 5, threads: int = 2) -> ProcessSample:
    return ProcessSample(trial, rss, fds, threads, 0, 0.0, wall, cpu)


def test_time_ratios_are_the_last_window_over_the_window_up_to_the_baseline():
    # trials 1..30, baseline 10, window 5: first = trials 6..10, last = trials 26..30
    samples = [_sample(0, 0.0, 0.0)] + [_sample(i, wall=float(i), cpu=0.5 * i + (100.0 if i == 1 else 0.0)) for i in range(1, 31)]
    f = soak_figures(samples, baseline=10, window=5)
    assert f["window_trials"] == 5
    assert f["trial_wall_s_first"] == pytest.approx(8.0) and f["trial_wall_s_last"] == pytest.approx(28.0)
    assert f["wall_s_ratio_last_first"] == pytest.approx(28.0 / 8.0, abs=1e-3)
    assert f["cpu_s_ratio_last_first"] == pytest.approx(14.0 / 4.0, abs=1e-3)  # trial 1's one-off cost lies outside
    grown = samples[:-1] + [_sample(30, 30.0, 15.0, rss=130, fds=7, threads=1)]
    g = soak_figures(grown, baseline=10, window=5)
    assert (g["rss_growth_ratio"], g["fd_growth"], g["thread_growth"]) == (1.3, 2, -1)
    # memory flickering between two levels with the kind of trial: single samples differ, the window's peak does not
    flicker = [_sample(i, 1.0, 1.0, rss=100 if i % 2 else 120) for i in range(0, 31)]
    h = soak_figures(flicker, baseline=9, window=5)  # trial 9 low, trial 30 high
    assert (h["rss_growth_ratio"], h["rss_growth_ratio_window_max"]) == (1.2, 1.0)
    assert g["rss_growth_ratio_window_max"] == 1.3
    with pytest.raises(ValueError):
        soak_figures(samples, baseline=30)


def test_plan_cycles_pairs_then_seeds_and_repeats():
    plan = plan_soak(["case1", "table1_a"], ["pignn", "fkm"], trials=45, seeds=5, seed0=10)
    assert [(t.task, t.controller, t.seed) for t in plan[:5]] == [
        ("case1", "pignn", 10), ("case1", "fkm", 10), ("table1_a", "pignn", 10), ("table1_a", "fkm", 10), ("case1", "pignn", 11)]
    assert plan[20:40] == plan[:20]  # the sequence repeats every pairs x seeds trials
    assert {t.seed for t in plan} == set(range(10, 15))


def test_repeats_are_compared_with_the_first_run_of_the_same_trial():
    def o(task, seed, digest):
        return {"task": task, "controller": "fkm", "seed": seed, "figures_sha256": digest}

    outcomes = [o("case1", 0, "a"), o("case1", 1, "b"), o("case1", 0, "a"), o("case1", 1, "c"), o("case4", 0, "a"),
                o("case1", 0, "a")]
    assert repeats_differing(outcomes) == (3, [4])
    assert repeats_differing(outcomes[:3]) == (1, [])


def test_bench_soak_json_on_tiny_real_trials(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "coiler.cli", "bench", "soak", "--trials", "3", "--baseline", "1", "--tasks", "case1",
         "--controllers", "fkm", "--seeds", "1", "--duration", "0.1", "--runs", str(tmp_path), "--json"],
        capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (out["trials"], out["workers"], out["baseline_trial"]) == (3, 1, 1)
    for key in ("rss_growth_ratio", "fd_growth", "thread_growth", "clients_open", "wall_s_ratio_last_first",
                "cpu_s_ratio_last_first"):
        assert key in out and key in out["per_worker"][0]
    w = out["per_worker"][0]
    assert w["pid"] != out["bench_pid"] and w["rss_mb_at_baseline"] > 0  # the trials ran in a spawned worker
    assert (out["clients_open"], out["fd_growth"], out["thread_growth"]) == (0, 0, 0)  # a trial closes what it opens
    assert proc.returncode == (0 if out["success"] else 1)
    assert out["repeats_compared"] == 2 and out["repeats_identical"]  # seed 0 three times: one trial, three times
    assert len(list((tmp_path).glob("bench_soak_*/worker_0/*"))) == 3  # three run folders

