"""Closed-loop regression and determinism: a short seeded headless trial against a stored trace.

Three checks, each true where it is asserted:
- Same seed, same result: two runs in one process agree exactly (one machine repeats itself bit for bit).
- With the kernels pinned to their AVX2 code paths (`PINNED_ENV`: OpenBLAS ``Haswell``, torch ``avx2``, numpy without
  AVX-512; any x86-64 with AVX2), the trace matches the stored one to 1e-9: the stored trace is recorded with them (on an
  AVX2-only AMD EPYC, 2026-12-17; on the AVX-512 machine before it, OpenBLAS Haswell alone reproduced its recording
  exactly). This is the strict regression check.
- With whatever kernels this machine picks, the trace matches the stored one within a tolerance set from a measured
  cross-machine spread, and the discrete outcome (the controller status of every tick) exactly. Floating-point results
  differ between processors (OpenBLAS picks its kernels by CPU), and a closed loop amplifies the difference.
  ``python tests/test_closed_loop.py --spread`` re-measures it: it runs the trace under forced OpenBLAS kernels
  (Haswell, SkylakeX, Sandybridge, Prescott), torch kernels (ATEN_CPU_CAPABILITY default/avx2) and numpy without its
  AVX-512 dispatch, and prints the largest pairwise difference. Measured on 2026-12-15 with the Cartesian motion shaping
  (8 variants + the stored trace): truth keypoints 3.9 mm, twist 0.010 m/s (linear) and 0.178 rad/s (ωz, during the
  probing phase); every variant gave the same controller statuses. The tolerances below are about 2.5x those figures:
  loose for the angular rate, which is why the pinned check above is the strict one. Re-measured on 2026-12-17 on an
  AVX2-only AMD EPYC for the re-recorded trace (the tuned probe order; 7 variants, SkylakeX skipped): 0.08 mm,
  0.0086 m/s, 0.013 rad/s, the same statuses — within the AVX-512 machine's spread, so the tolerances stay.

The trace (tests/data/closed_loop_trace.json) is written by ``python tests/test_closed_loop.py --record`` (it records with
`PINNED_ENV`, so the strict check stays valid; re-record only for an intended change of the traced controller);
the failure message prints the largest difference. Kernel variants this CPU lacks (OpenBLAS SkylakeX without AVX-512)
are skipped by ``--spread``.
"""

import itertools
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from coiler.tasks import load_task
from coiler.trial import TrialOptions, run_trial

TRACE = Path(__file__).parent / "data" / "closed_loop_trace.json"
CASES = [("case1", "online_learning", 3, 2.0)]
# OpenBLAS, torch and numpy held to their AVX2 code paths: the same kernels on AVX2-only (e.g. AMD EPYC) and AVX-512 CPUs
PINNED_ENV = {"OPENBLAS_CORETYPE": "Haswell", "ATEN_CPU_CAPABILITY": "avx2",
              "NPY_DISABLE_CPU_FEATURES": "AVX512F,AVX512CD,AVX512_SKX,AVX512_CLX,AVX512_CNL,AVX512_ICL,AVX512_SPR"}
CROSS_MACHINE_TOL = {"truth_keypoints_m": 1e-2, "twist_linear_m_s": 0.025, "twist_angular_rad_s": 0.45}
SPREAD_VARIANTS = {
    "default": {},
    "blas_haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "blas_skylakex": {"OPENBLAS_CORETYPE": "SkylakeX"},
    "blas_sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "blas_prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "aten_default": {"ATEN_CPU_CAPABILITY": "default"},
    "aten_avx2": {"ATEN_CPU_CAPABILITY": "avx2"},
    "numpy_no_avx512": {"NPY_DISABLE_CPU_FEATURES": "AVX512F,AVX512CD,AVX512_SKX,AVX512_CLX,AVX512_CNL,AVX512_ICL,AVX512_SPR"},
}


def _trace(runs: Path, task: str, controller: str, seed: int, duration: float) -> dict:
    s = run_trial(load_task(task), TrialOptions(controller=controller, seed=seed, duration_s=duration, runs_root=runs))
    ticks = [json.loads(line) for line in (Path(s["run_dir"]) / "ticks.jsonl").read_text().splitlines()]
    return {
        "truth_keypoints_m": [t["truth_keypoints_m"] for t in ticks],
        "twist": [t["twist"] for t in ticks],
        "controller_status": [t["controller_status"] for t in ticks],
    }


def _all_traces(runs: Path) -> dict:
    return {f"{task}/{controller}/{seed}": _trace(runs, task, controller, seed, duration)
            for task, controller, seed, duration in CASES}


SIGILL = 4


def _traces_in_subprocess(env_extra: dict, tmp: Path, allow_missing_kernels: bool = False) -> dict | None:
    """The traces computed in a fresh interpreter with ``env_extra`` set before numpy/torch load their kernels.

    allow_missing_kernels: None instead of a failure when the interpreter dies of an illegal instruction (a kernel
    variant this CPU does not have, e.g. OpenBLAS SkylakeX without AVX-512)."""
    out = tmp / "trace.json"
    env = {**os.environ, **env_extra}
    proc = subprocess.run([sys.executable, __file__, "--trace-out", str(out)], env=env, capture_output=True, text=True, timeout=600)
    if allow_missing_kernels and proc.returncode in (-SIGILL, 128 + SIGILL):
        return None
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(out.read_text())


def _differences(a: dict, b: dict) -> dict:
    """Largest absolute differences between two traces of one case, by quantity."""
    twist = np.abs(np.asarray(a["twist"], float) - np.asarray(b["twist"], float))
    return {
        "truth_keypoints_m": float(np.max(np.abs(np.asarray(a["truth_keypoints_m"], float) - np.asarray(b["truth_keypoints_m"], float)))),
        "twist_linear_m_s": float(twist[:, :2].max()),
        "twist_angular_rad_s": float(twist[:, 2].max()),
    }


def _has_avx2_x86() -> bool:
    if platform.machine() not in ("x86_64", "AMD64"):
        return False
    try:
        return " avx2" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return tmp_path_factory.mktemp("runs")


@pytest.mark.parametrize("task, controller, seed, duration", CASES)
def test_same_seed_same_result_and_within_cross_machine_spread_of_stored_trace(runs, task, controller, seed, duration):
    a = _trace(runs, task, controller, seed, duration)
    b = _trace(runs, task, controller, seed, duration)
    assert a == b, "two runs with the same seed differ"
    stored = json.loads(TRACE.read_text())[f"{task}/{controller}/{seed}"]
    assert a["controller_status"] == stored["controller_status"]
    for key, diff in _differences(a, stored).items():
        assert diff < CROSS_MACHINE_TOL[key], (f"{key}: max difference to the stored trace {diff:.3g} exceeds the measured "
                                               f"cross-machine spread allowance {CROSS_MACHINE_TOL[key]:.3g}")


@pytest.mark.skipif(not _has_avx2_x86(), reason="OpenBLAS Haswell kernels need an x86-64 CPU with AVX2")
def test_pinned_kernels_match_stored_trace_exactly(tmp_path):
    got = _traces_in_subprocess(PINNED_ENV, tmp_path)
    stored = json.loads(TRACE.read_text())
    for key in stored:
        assert got[key]["controller_status"] == stored[key]["controller_status"]
        for name, diff in _differences(got[key], stored[key]).items():
            assert diff < 1e-9, f"{key} {name}: max difference to the stored trace {diff:.3g} (re-record only for an intended change)"


def test_other_seed_other_result(runs):
    a = _trace(runs, "case1", "online_learning", 3, 0.5)
    b = _trace(runs, "case1", "online_learning", 4, 0.5)
    assert a["truth_keypoints_m"] != b["truth_keypoints_m"]


def _measure_spread() -> dict:
    traces = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, env in SPREAD_VARIANTS.items():
            print(f"trace under {name} ...", file=sys.stderr)
            got = _traces_in_subprocess(env, Path(tmp), allow_missing_kernels=True)
            if got is None:
                print(f"  {name}: this CPU lacks those kernels (illegal instruction), skipped", file=sys.stderr)
                continue
            traces[name] = got
    traces["stored"] = json.loads(TRACE.read_text())
    worst: dict = {}
    same_status = True
    for a, b in itertools.combinations(traces, 2):
        for key in traces["stored"]:
            same_status &= traces[a][key]["controller_status"] == traces[b][key]["controller_status"]
            for name, diff in _differences(traces[a][key], traces[b][key]).items():
                worst[name] = max(worst.get(name, 0.0), diff)
    return {"variants": len(SPREAD_VARIANTS), "same_controller_status": same_status,
            **{f"max_{k}": v for k, v in worst.items()}}


if __name__ == "__main__":
    if "--record" in sys.argv:
        with tempfile.TemporaryDirectory() as tmp:
            TRACE.write_text(json.dumps(_traces_in_subprocess(PINNED_ENV, Path(tmp))))  # always with the pinned kernels
        print(f"wrote {TRACE}")
    elif "--trace-out" in sys.argv:
        with tempfile.TemporaryDirectory() as tmp:
            Path(sys.argv[sys.argv.index("--trace-out") + 1]).write_text(json.dumps(_all_traces(Path(tmp))))
    elif "--spread" in sys.argv:
        print(json.dumps(_measure_spread()))
