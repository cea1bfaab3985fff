"""The trial protocols (`coiler.stopping`): where the hold and the converged rules end a trial on known error traces,
and that the protocol is part of a batch trial's key and record (a resumed batch never mixes protocols)."""

import json
from types import SimpleNamespace

import pytest

from coiler.cli import main
from coiler.result_store import KeyMaker
from coiler.stopping import CONVERGED, HOLD, StopProtocol, StopRule
from coiler.suites import load_suite
from coiler.tasks import load_task

TICK_HZ = 10.0


def _end_tick(protocol: StopProtocol, errors: list[float], tol: float = 0.01, hold_s: float = 1.0) -> int | None:
    """The tick at which ``protocol`` ends a trial with these per-tick errors (None: it runs to its limit)."""
    rule = StopRule(protocol, tol, hold_s, TICK_HZ)
    ticks = []
    for k, e in enumerate(errors):
        ticks.append(SimpleNamespace(time_s=k / TICK_HZ, shape_error_m=e))
        if rule(ticks):
            assert rule.ended_s == pytest.approx(k / TICK_HZ)
            return k
    assert rule.ended_s is None
    return None


def _ramp(n: int = 150) -> list[float]:
    """3 cm falling by 0.7 mm per tick to a 2 mm floor (reached at tick 40): within 1 cm from tick 29."""
    return [max(0.002, 0.03 - 0.0007 * k) for k in range(n)]


def test_the_hold_rule_ends_once_the_tolerance_held_for_1s_and_the_error_settled_by_1mm():
    # within tolerance from tick 29, so held over 1 s from tick 39; settled (|e_k - e_(k-10)| < 1 mm) from tick 49:
    # e_39 = 2.7 mm and e_49 = 2.0 mm (0.7 mm apart), while e_38 = 3.4 mm is 1.4 mm above e_48
    assert _end_tick(HOLD, _ramp()) == 49


def test_the_converged_rule_runs_on_until_the_error_is_steady_over_2s():
    # the floor starts at tick 40: the first 2 s window with a range under 0.5 mm is ticks 40..60 (39..59 holds 2.7 mm)
    assert _end_tick(CONVERGED, _ramp()) == 60
    assert _end_tick(StopProtocol(rule="converged", window_s=1.0, change_m=0.0005), _ramp()) == 50


def test_neither_rule_ends_a_trial_that_never_held_the_tolerance():
    flat_miss = [0.012] * 200  # steady, but 2 mm above the tolerance: runs to its time limit under both rules
    assert _end_tick(HOLD, flat_miss) is None and _end_tick(CONVERGED, flat_miss) is None
    dip = [0.02] * 20 + [0.009] * 5 + [0.02] * 100  # within tolerance for 0.5 s only: success is not decided
    assert _end_tick(CONVERGED, dip) is None


def test_a_trial_that_held_the_tolerance_and_drifted_off_ends_once_steady():
    trace = [0.005] * 15 + [0.005 + 0.001 * k for k in range(10)] + [0.015] * 60  # held 1 s, then 1.5 cm, steady
    assert _end_tick(HOLD, trace) == 10  # the hold rule ended it at the first second within tolerance
    assert _end_tick(CONVERGED, trace) == 25 + 20  # 1.5 cm from tick 25 on: steady over the 2 s window 25..45


def test_the_table1_suite_measures_the_converged_error_and_a_plain_suite_keeps_the_hold_rule(tmp_path):
    assert load_suite("table1").stop == StopProtocol(rule="converged", window_s=2.0, change_m=0.0005)
    plain = tmp_path / "plain.yaml"
    plain.write_text("name: plain\ntasks: [case1]\nseeds: 1\n")
    assert load_suite(str(plain)).stop == HOLD


def test_the_protocol_is_in_the_key_and_the_hold_rule_keeps_the_keys_made_before_protocols():
    keys = KeyMaker()
    task = load_task("case1")
    hold, conv = keys(task, "fkm", 0), keys(task, "fkm", 0, protocol=CONVERGED.record())
    assert hold.key == keys(task, "fkm", 0, protocol=HOLD.record()).key
    assert "protocol" not in hold.fields()  # the key of a hold-rule trial is what it was before protocols
    assert conv.key != hold.key and conv.fields()["protocol"] == {"rule": "converged", "window_s": 2.0, "change_m": 0.0005}
    other = keys(task, "fkm", 0, protocol=StopProtocol(rule="converged", window_s=3.0).record())
    assert other.key != conv.key


def test_trials_under_the_converged_protocol_record_it_and_do_not_reuse_hold_records(tmp_path, capsys):
    out = tmp_path / "batch"
    base = ["trials", "--tasks", "case1", "--controllers", "fkm", "--seeds", "1", "--duration", "0.3", "--workers", "1",
            "--no-progress", "--out", str(out), "--json"]
    assert main(base) in (0, 1)
    first = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert first["protocol"] == {"rule": "hold"} and first["trials_run"] == 1
    assert main([*base, "--stop", "converged"]) in (0, 1)
    second = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert second["protocol"]["rule"] == "converged" and second["trials_run"] == 1 and second["trials_reused"] == 0
    records = [json.loads(p.read_text()) for p in (out / "records").glob("*.json")]
    assert sorted(r["summary"]["protocol"]["rule"] for r in records) == ["converged", "hold"]
    for r in records:
        assert r["summary"]["protocol"]["ended_early_s"] is None  # 0.3 s: both ran to the duration
        assert r["summary"]["task_e_p_cm2"] > 0.0


def test_the_table2_suite_is_case1_and_case4_by_10_seeds_under_the_converged_protocol():
    suite = load_suite("table2")
    assert suite.tasks == ["case1", "case4"] and suite.seeds == 10 and suite.stop == CONVERGED


def test_a_suite_file_does_not_key_trials_but_a_config_a_trial_reads_does(tmp_path):
    import shutil

    from coiler.core.config import config_root
    from coiler.result_store import configs_sha256

    root = tmp_path / "configs"
    shutil.copytree(config_root(), root)
    before = configs_sha256(root)
    (root / "suites" / "table1.yaml").write_text((root / "suites" / "table1.yaml").read_text() + "# edited\n")
    assert configs_sha256(root) == before  # a suite's tasks, seeds and protocol enter the key themselves
    (root / "loop.yaml").write_text((root / "loop.yaml").read_text() + "# edited\n")
    assert configs_sha256(root) != before
