"""Trial suites: `coiler trials --suite` runs a suite's tasks x seeds and pools each controller's trials over its tasks
(the paper's Table 1 layout); a suite file is validated like every config."""

import json

import numpy as np
import pytest

from coiler.cli import main
from coiler.suites import load_suite, pooled_table
from coiler.tasks import load_task


def _trial(task, ctrl, seed, ok, err, t, p99, decision_p99=None):
    return {"task": task, "controller": ctrl, "seed": seed, "success": ok, "reason": "ok", "task_error_cm": err,
            "task_time_s": t, "tick_compute_ms_p99": p99, "tick_decision_ms_p99": decision_p99, "overruns": 0,
            "wall_time_s": 1.0, "sim_time_s": 2.0, "run_dir": ""}


def test_pooled_table_pools_every_task_of_a_controller():
    trials = [_trial("a", "x", 0, True, 0.2, 3.0, 10.0, 4.0), _trial("b", "x", 0, False, 1.4, None, 30.0, 8.0),
              _trial("a", "y", 0, True, 0.4, 5.0, 12.0)]
    table = pooled_table(trials)
    assert set(table) == {"x", "y"}
    x = table["x"]
    assert (x["trials"], x["successes"], x["tasks"]) == (2, 1, ["a", "b"])
    assert x["task_error_cm_mean"] == pytest.approx(0.8) and x["task_error_cm_mean_success"] == pytest.approx(0.2)
    assert x["task_time_s_mean"] == pytest.approx(3.0)  # over the trials that reached the tolerance
    assert x["tick_compute_ms_p99"] == pytest.approx(float(np.percentile([10.0, 30.0], 99)))
    assert x["tick_decision_ms_p99"] == pytest.approx(float(np.percentile([4.0, 8.0], 99)))
    assert table["y"]["trials"] == 1 and table["y"]["tick_decision_ms_p99"] is None  # a record from before the key


def test_the_table1_suite_is_the_five_3d_targets_by_20_seeds_on_the_untrained_fiber():
    suite = load_suite("table1")
    assert suite.tasks == [f"table1_{c}" for c in "abcde"] and suite.seeds == 20
    for name in suite.tasks:
        task = load_task(name)
        assert task.cell == "dual" and task.config.fiber == "fiber_untrained_3d"


def test_trials_with_a_suite_print_one_row_per_controller(tmp_path, capsys):
    suite = tmp_path / "mine.yaml"
    suite.write_text("name: mine\ntasks: [case1, case2]\nseeds: 1\n")
    code = main(["trials", "--suite", str(suite), "--controllers", "fkm", "--duration", "0.3", "--workers", "1",
                 "--no-progress", "--out", str(tmp_path / "batch"), "--json"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code in (0, 1)
    assert out["suite"] == "mine" and out["tasks"] == ["case1", "case2"] and out["seeds"] == 1
    assert set(out["table"]) == {"fkm"} and out["table"]["fkm"]["trials"] == 2
    assert out["table"]["fkm"]["tasks"] == ["case1", "case2"]
    assert set(out["table_by_task"]) == {"case1", "case2"}
    for key in ("successes", "trials", "task_error_cm_mean", "task_time_s_mean", "tick_compute_ms_p99"):
        assert key in out["table"]["fkm"]
    row = out["table"]["fkm"]
    assert 0.0 < row["tick_decision_ms_p99"] <= row["tick_compute_ms_p99"]  # frame to twist is part of the tick


@pytest.mark.parametrize("argv, words", [
    (["--suite", "table1", "--tasks", "case1"], "--suite and --tasks"),
    (["--suite", "no_such_suite"], "no_such_suite"),
])
def test_bad_suite_arguments_are_one_line_exit_2(tmp_path, capsys, argv, words):
    assert main(["trials", *argv, "--controllers", "fkm", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


def test_a_suite_file_with_a_repeated_task_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ntasks: [case1, case1]\nseeds: 2\n")
    assert main(["trials", "--suite", str(bad), "--controllers", "fkm", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml" in err[0] and "distinct" in err[0]


def test_all_controllers_of_a_two_arm_suite_are_the_two_arm_table_methods():
    from coiler.controller_registry import CONTROLLERS, table_names

    planar, dual = table_names(dual=False), table_names(dual=True)
    assert "rod_physical" in planar and "rod_physical" not in dual  # planar only
    assert "structured" not in planar and "structured" not in dual  # experimental: no shipped model, named explicitly
    assert set(dual) == {"pignn", "no_physics", "gnn_online_residual", "online_learning", "fkm", "pure_physical"}
    assert all(CONTROLLERS[n].dual is not None for n in dual)


def test_a_planar_only_controller_on_a_two_arm_suite_is_one_line_exit_2(tmp_path, capsys):
    assert main(["trials", "--suite", "table1", "--controllers", "rod_physical", "--seeds", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "rod_physical" in err and "planar only" in err and "table1_a" in err
    assert not (tmp_path / "b").exists()  # refused before any trial
