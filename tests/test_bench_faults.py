"""`coiler bench faults`: the fault wrappers are seeded and do what they say; the limit monitor checks every command;
a one-seed, short bench runs end to end."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from coiler.cli import main
from coiler.core.types import Frame, JointCommand, Keypoints, SensorStatus
from coiler.faults import FaultMix, FaultySensor, LimitMonitor, NanBurstPredictor

N = 13


class StillSensor:
    def reset(self): pass

    def step(self, frames, gripper_positions_m=None):
        return Keypoints(np.tile(np.arange(N, dtype=float)[:, None], (1, 2)) * 0.05, np.ones(N), SensorStatus.OK, frames[0].timestamp_s)


def _frames(sensor, n=2000):
    sensor.reset()
    return [sensor.step((Frame(np.zeros((2, 2, 3), np.uint8), None, 0.1 * k),)) for k in range(n)]


def test_faulty_sensor_rates_and_seeding():
    mix = FaultMix()
    out = _frames(FaultySensor(StillSensor(), mix, seed=3))
    lost = np.mean([k.status == SensorStatus.LOST for k in out])
    seen = [k for k in out if k.status != SensorStatus.LOST]
    dropout = np.mean([1.0 - k.confidence.mean() for k in seen])
    truth = StillSensor().step((Frame(np.zeros((2, 2, 3), np.uint8), None, 0.0),)).positions_m
    resid = np.concatenate([(k.positions_m - truth)[k.confidence > 0].ravel() for k in seen])
    assert abs(lost - 0.1) < 0.02 and abs(dropout - 0.2) < 0.02 and abs(resid.std() - 0.002) < 2e-4
    again = _frames(FaultySensor(StillSensor(), mix, seed=3))
    assert all(np.array_equal(a.positions_m, b.positions_m, equal_nan=True) for a, b in zip(out, again))
    other = _frames(FaultySensor(StillSensor(), mix, seed=4), n=50)
    assert not all(np.array_equal(a.positions_m, b.positions_m, equal_nan=True) for a, b in zip(out, other))


def test_nan_burst_is_one_burst_of_the_given_length():
    class P:
        m = 2

        def jacobian(self, h, u): return np.zeros((N, 2)), np.zeros((2 * N, 3))

    p = NanBurstPredictor(P(), start=4, length=3)
    nan = [bool(np.isnan(p.jacobian(None, None)[1]).any()) for _ in range(12)]
    assert nan == [False] * 4 + [True] * 3 + [False] * 5


def test_limit_monitor_counts_every_command():
    class Kin:
        def tcp_pose(self, q):
            T = np.eye(4)
            T[:3, 3] = q[:3]
            return T

    class Rig:
        def command_arms(self, cmds): return True

    mon = LimitMonitor(Rig(), Kin(), [1.0] * 6, (-1.0, -1.0), (1.0, 1.0))
    ok = JointCommand(np.array([0.1, 0.1, 0.001, 0, 0, 0]), np.zeros(6))
    for cmd in (ok, JointCommand(ok.positions_rad, np.r_[0, 1.5, 0, 0, 0, 0]),
                JointCommand(np.array([1.2, 0, 0.01, 0, 0, 0]), np.zeros(6)),
                JointCommand(np.array([0.1, 0.1, -0.0001, 0, 0, 0]), np.zeros(6)), ok):
        assert mon.command_arms((cmd,))
    assert mon.commands == 5 and mon.counts == {"joint_speed": 1, "workspace": 1, "below_table": 1}


def test_short_bench_runs_end_to_end(tmp_path, capsys):
    code = main(["bench", "faults", "--tasks", "case1", "--seeds", "1", "--duration", "1.5", "--runs", str(tmp_path), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["trials_per_condition"] == 1 and out["crashes"] == 0
    assert out["servo_commands_checked"] == 2 * 15 * 50  # two trials of 15 ticks, 50 servo commands each (no stop)
    assert {"clean_successes", "fault_successes", "success_kept_ratio", "limit_exceedances", "floor_overrides"} <= set(out)
    assert out["limit_exceedances"] == 0 and out["lowest_tcp_mm"] >= 0.0
    faults = next((tmp_path).glob("bench_faults_*/faults"))
    ticks = [json.loads(line) for d in faults.glob("*_s0") for line in (d / "ticks.jsonl").read_text().splitlines()]
    assert any(t["sensor_status"] == "degraded" for t in ticks)


def test_bad_bench_arguments_exit_2(capsys):
    assert main(["bench", "faults", "--seeds", "0"]) == 2
    assert main(["bench", "faults", "--tasks", ","]) == 2
    assert main(["bench", "faults", "--duration", "nan"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("coiler: error: bench faults: argument --") for line in err)


# Processor code paths a closed loop can be forced onto (as in tests/test_closed_loop.py): OpenBLAS, torch and numpy
# kernels each held to another variant; the loop amplifies their rounding differences, the table-top limit must not care.
FORCED_PATHS = {
    "openblas_haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "aten_default": {"ATEN_CPU_CAPABILITY": "default"},
    "numpy_no_avx512": {"NPY_DISABLE_CPU_FEATURES": "AVX512F,AVX512CD,AVX512_SKX,AVX512_CLX,AVX512_CNL,AVX512_ICL,AVX512_SPR"},
}


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(FORCED_PATHS))
def test_fault_bench_keeps_every_command_above_the_table_under_forced_code_paths(tmp_path, path):
    """case4, seed 0, clean and under the fault mix, 6 s (before the hard limit this fault trial's commands went 0.52 mm
    under the table at 5.4 s on an AVX2 EPYC): no servo command below the table top, under each forced code path."""
    code = "import sys; from coiler.cli import main; sys.exit(main(sys.argv[1:]))"
    args = ["bench", "faults", "--tasks", "case4", "--seeds", "1", "--duration", "6", "--runs", str(tmp_path), "--json"]
    proc = subprocess.run([sys.executable, "-c", code, *args], env={**os.environ, **FORCED_PATHS[path]},
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["crashes"] == 0 and out["servo_commands_checked"] > 0
    assert out["limit_exceedances_by_kind"]["clean"]["below_table"] == 0 and out["limit_exceedances_by_kind"]["faults"]["below_table"] == 0
    assert out["lowest_tcp_mm"] >= 0.0
