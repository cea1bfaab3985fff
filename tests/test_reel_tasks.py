"""Reel tasks (coiler.tasks + coiler.core.reel): the shipped ones load, and bad reels are one line and exit 2 before
anything is written; the trial table's reel columns."""

from __future__ import annotations

import math

import pytest
import yaml

from coiler.batch import aggregate
from coiler.cli import main
from coiler.core.config import config_root
from coiler.suites import load_suite
from coiler.tasks import load_task

REEL_TASKS = ["reel_half", "reel_one", "reel_0p6_half", "tune_reel_1p0_three_quarter"]


@pytest.mark.parametrize("name", REEL_TASKS)
def test_shipped_reel_tasks_load(name):
    task = load_task(name)
    assert task.cell == "planar" and task.config.reel is not None and task.config.wrap_target_rad > 0
    assert task.config.recorded_path and "--reel" in task.config.made_by


def test_the_reel_suite_lists_the_reel_tasks_not_the_tuning_one():
    suite = load_suite("reel")
    assert set(suite.tasks) == {"reel_half", "reel_one", "reel_0p6_half"} and suite.seeds == 20


def _variant(tmp_path, base: str, **changes) -> str:
    doc = yaml.safe_load((config_root() / "tasks" / f"{base}.yaml").read_text())
    for key, value in changes.items():
        if key.startswith("reel."):
            doc["reel"][key[5:]] = value
        else:
            doc[key] = value
    path = tmp_path / f"{base}_bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


BAD = [
    ("overlaps the clip", "reel_half", {"reel.center_m": [0.02, 0.06]}, "overlaps the clip"),
    ("overlaps the arm's base", "reel_half", {"reel.center_m": [0.12, 0.75]}, "overlaps the arm's base"),
    ("below the minimum bend radius", "reel_half", {"reel.radius_m": 0.015}, "minimum bend radius"),
    ("a wrap out of reach", "reel_half", {"wrap_target_rad": 6 * math.pi}, "needs"),
    ("on the two-arm cell", "table1_a", {"reel": {"center_m": [0.0, 0.3], "radius_m": 0.05}, "wrap_target_rad": 3.1416},
     "planar cell"),
    ("a wrap without a reel", "case1", {"wrap_target_rad": 3.1416}, "go together"),
]


@pytest.mark.parametrize("case, base, changes, needle", BAD, ids=[b[0] for b in BAD])
def test_bad_reels_are_one_line_exit_2_and_write_nothing(tmp_path, capsys, case, base, changes, needle):
    path = _variant(tmp_path, base, **changes)
    runs = tmp_path / "runs"
    assert main(["run", "--task", path, "--runs", str(runs), "--json"]) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("pybullet build time")]
    assert len(err) == 1 and needle in err[0], err
    assert not runs.exists()


def test_make_task_refuses_a_bad_reel_before_driving(tmp_path, capsys):
    out = tmp_path / "t.yaml"
    assert main(["make-task", "--name", "t", "--fiber", "fiber_1p0", "--reel", "0.0 0.05 0.08", "--wrap", "3.14",
                 "--path", "0.1 0.4 0", "--out", str(out)]) == 2
    assert "overlaps the clip" in capsys.readouterr().err and not out.exists()
    assert main(["make-task", "--name", "t", "--fiber", "fiber_1p0", "--reel", "0.05 0.4 0.08",
                 "--path", "0.1 0.4 0", "--out", str(out)]) == 2
    assert "--wrap" in capsys.readouterr().err and not out.exists()


def _summary(seed, reel=None):
    return {"success": True, "seed": seed, "task_error_cm": 1.0, "task_time_s": 2.0, "tick_compute_ms_p99": 1.0,
            "overruns": 0, "wall_time_s": 1.0, "sim_time_s": 1.0, "reel": reel}


def test_the_table_adds_reel_columns_only_for_reel_trials():
    rows = [_summary(0, {"bend_radius_violation": False, "wrap_error_deg": 2.0}),
            _summary(1, {"bend_radius_violation": True, "wrap_error_deg": 6.0})]
    row = aggregate(rows)
    assert row["bend_radius_violations"] == 1 and row["wrap_error_deg_mean"] == pytest.approx(4.0)
    plain = aggregate([_summary(0), _summary(1)])
    assert "bend_radius_violations" not in plain and "wrap_error_deg_mean" not in plain
