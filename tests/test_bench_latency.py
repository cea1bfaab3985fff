"""`coiler bench latency`: its figures from ticks (against percentiles computed here), the JSON contract on a tiny
configuration, and bad input as one-line exit 2."""

import json
import subprocess
import sys

import numpy as np
import pytest

from coiler.bench.latency import controller_figures, stage_figures
from coiler.cli import main


def _tick(perceive, control, compute, cpu=None, plan=None):
    t = {"perceive": perceive, "control": control, "render": 10.0}
    if cpu is not None:
        t["decision_cpu"] = cpu
        t["perceive_cpu"] = 0.5 * perceive
    if plan is not None:
        t["ctrl_plan_ms"] = plan
    return {"timings_ms": t, "compute_ms": compute}


def test_figures_pool_the_ticks_of_all_trials():
    rng = np.random.default_rng(3)
    perceive, control = rng.uniform(1, 4, 200), rng.uniform(0.5, 2, 200)
    perceive[17] = 40.0  # one stalled perceive
    ticks = [_tick(p, c, p + c + 5.0, cpu=0.9 * (p + c), plan=0.5 * c) for p, c in zip(perceive, control)]
    summaries = [{"overruns": 1, "success": True, "solver_timeouts": 2}, {"overruns": 0, "success": False}]
    f = controller_figures(ticks, summaries)
    decision = perceive + control
    assert f["tick_decision_ms_p50"] == pytest.approx(np.percentile(decision, 50), abs=1e-3)
    assert f["tick_decision_ms_p99"] == pytest.approx(np.percentile(decision, 99), abs=1e-3)
    assert f["tick_decision_ms_max"] == pytest.approx(decision.max(), abs=1e-3)
    assert f["tick_decision_cpu_ms_max"] == pytest.approx(0.9 * decision.max(), abs=1e-3)
    assert f["tick_compute_ms_max"] == pytest.approx(decision.max() + 5.0, abs=1e-3)
    assert f["perceive_ms_max_over_p50"] == pytest.approx(40.0 / np.median(perceive), abs=1e-3)
    assert f["perceive_cpu_ms_max_over_p50"] == pytest.approx(40.0 / np.median(perceive), abs=1e-3)
    assert (f["trials"], f["ticks"], f["overruns"], f["successes"], f["solver_timeouts"]) == (2, 200, 1, 1, 2)
    s = f["stages"]
    assert s["perceive_ms_p99"] == pytest.approx(np.percentile(perceive, 99), abs=1e-3)
    assert s["plan_ms_p50"] == pytest.approx(np.percentile(0.5 * control, 50), abs=1e-3)
    assert "motion_ms_p50" not in s  # a stage the ticks do not have is left out
    assert stage_figures(ticks) == s


def test_bench_latency_json_on_a_tiny_configuration_with_load(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "coiler.cli", "bench", "latency", "--cell", "planar", "--controllers", "fkm", "--seeds", "1",
         "--duration", "0.5", "--load", "1", "--runs", str(tmp_path), "--json"],
        capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["cell"] == "planar" and out["load_trials"] == 1 and out["load_trials_started"] >= 1
    row = out["controllers"]["fkm"]
    assert row["ticks"] == 5 and row["trials"] == 1
    for key in ("tick_decision_ms_p50", "tick_decision_ms_p99", "tick_decision_ms_max", "tick_compute_ms_p99"):
        assert row[key] > 0
    assert row["tick_decision_ms_p50"] <= row["tick_decision_ms_p99"] <= row["tick_decision_ms_max"]
    for stage in ("render", "perceive", "control", "motion", "physics", "plan"):
        assert out["stages"][f"{stage}_ms_p50"] <= out["stages"][f"{stage}_ms_p99"]
    assert set(out["aims_met"]) == {"tick_decision_ms_p99", "tick_decision_ms_max"}


@pytest.mark.parametrize("argv, fragment", [
    (["bench", "latency", "--load", "-1"], "--load"),
    (["bench", "latency", "--controllers", "magic"], "unknown controller 'magic'"),
    (["bench", "latency", "--cell", "planar", "--tasks", "table1_a"], "table1_a"),
    (["bench", "latency", "--cell", "dual", "--controllers", "rod_physical"], "planar only"),
])
def test_bench_latency_bad_input_is_one_line_exit_2(capsys, argv, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1
