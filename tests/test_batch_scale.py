"""Batches at scale: records resume an interrupted batch, a torn file is never a result, a trial's key follows its inputs,
and the figures are the same from one worker, two worker processes and Ray."""

import json
import shutil
import sys

import pytest

from coiler.batch import plan_batch, run_batch
from coiler.cli import main
from coiler.core.errors import ConfigError
from coiler.result_store import KeyMaker, ResultStore, figures
from coiler.tasks import load_task

GRID = dict(tasks=["case1"], controllers=["fkm", "pignn"], seeds=[0, 1], duration_s=0.6)


def _records(folder) -> dict:
    store = ResultStore(folder)
    return {k: store.read(k) for k in store.keys()}


@pytest.fixture(scope="module")
def serial_batch(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    result = run_batch(out=out, workers=1, progress=False, **GRID)
    return out, result


def test_a_batch_writes_one_record_per_trial_and_the_table(serial_batch):
    out, result = serial_batch
    assert result["trials_run"] == 4 and result["trials_reused"] == 0 and result["complete"]
    recs = _records(out)
    assert len(recs) == 4
    assert sorted((s["controller"], s["seed"]) for s in recs.values()) == [("fkm", 0), ("fkm", 1), ("pignn", 0), ("pignn", 1)]
    assert all(s["sim_time_s"] == pytest.approx(0.6) for s in recs.values())
    table = json.loads((out / "table.json").read_text())
    assert table["table"]["case1"]["fkm"]["trials"] == 2 and table["trials_finished"] == 4
    assert (out / "table.md").read_text().count("| case1 |") == 2 and (out / "table.png").stat().st_size > 1000


def test_resume_reuses_finished_records_and_redoes_the_interrupted_ones(serial_batch, tmp_path):
    out, first = serial_batch
    work = tmp_path / "batch"
    shutil.copytree(out, work)
    store = ResultStore(work)
    keys = store.keys()
    # a kill mid-trial: that trial has no record, and its writer may have left a half-written temp file behind
    gone = store.path(keys[0])
    stale = gone.with_name(f".{gone.name}.abc123.tmp")
    stale.write_text(gone.read_text()[:40])
    gone.unlink()
    # a record cut short by hand (cannot come from the atomic writer) is not a result either
    torn = store.path(keys[1])
    torn.write_text(torn.read_text()[:-50])
    assert store.read(keys[1]) is None and set(store.keys()) == set(keys[2:])
    again = run_batch(out=work, workers=1, progress=False, **GRID)
    assert again["trials_run"] == 2 and again["trials_reused"] == 2
    assert figures(again["table"]) == figures(first["table"]) and figures(again["trials"]) == figures(first["trials"])
    rerun = run_batch(out=work, workers=1, progress=False, **GRID)
    assert rerun["trials_run"] == 0 and rerun["trials_reused"] == 4


def test_two_workers_give_the_same_figures_as_one(serial_batch, tmp_path):
    out, first = serial_batch
    result = run_batch(out=tmp_path / "pool", workers=2, progress=False, **GRID)
    assert result["trials_run"] == 4
    one, two = _records(out), _records(tmp_path / "pool")
    assert one.keys() == two.keys()
    for key in one:
        assert figures(one[key]) == figures(two[key]), one[key]["controller"]
    assert figures(result["table"]) == figures(first["table"])


def test_a_local_ray_cluster_gives_the_same_figures(serial_batch, tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (the optional extra coiler[ray]; CI installs only .[test])")
    out, first = serial_batch
    result = run_batch(out=tmp_path / "ray", workers=2, backend="ray", progress=False, **GRID)
    assert result["trials_run"] == 4
    one, ray_ = _records(out), _records(tmp_path / "ray")
    assert {k: figures(v) for k, v in one.items()} == {k: figures(v) for k, v in ray_.items()}


def test_report_rebuilds_the_table_from_the_records(serial_batch, tmp_path, capsys):
    out, first = serial_batch
    work = tmp_path / "b"
    shutil.copytree(out, work)
    for name in ("table.json", "table.md", "table.png"):
        (work / name).unlink()
    ResultStore(work).path(ResultStore(work).keys()[0]).unlink()  # a batch still running: 3 of 4 finished
    assert main(["report", str(work), "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["trials_finished"] == 3 and res["trials_planned"] == 4 and res["complete"] is False
    assert sum(r["trials"] for r in res["table"]["case1"].values()) == 3
    assert (work / "table.png").is_file() and "3 of 4" in (work / "table.md").read_text()
    assert main(["report", str(tmp_path / "nowhere")]) == 2


def test_a_trial_key_follows_the_task_content_not_its_formatting(tmp_path):
    src = load_task("case1").source
    text = open(src).read()
    (tmp_path / "same.yaml").write_text("# a comment changes nothing\n" + text)
    (tmp_path / "tighter.yaml").write_text(text.replace("tolerance_m:", "tolerance_m: 0.009  #", 1))
    keys = KeyMaker()
    base = keys(load_task("case1"), "fkm", 0).key
    assert keys(load_task(str(tmp_path / "same.yaml")), "fkm", 0).key == base
    tighter = load_task(str(tmp_path / "tighter.yaml"))
    assert tighter.config.tolerance_m == pytest.approx(0.009)
    assert keys(tighter, "fkm", 0).key != base
    assert keys(load_task("case1"), "fkm", 1).key != base and keys(load_task("case1"), "pignn", 0).key != base
    assert keys(load_task("case1"), "fkm", 0, duration_s=2.0).key != base


def test_a_changed_task_file_reruns_only_its_trials(tmp_path):
    task = tmp_path / "mine.yaml"
    text = open(load_task("case1").source).read()
    task.write_text(text.replace("name: case1", "name: mine", 1))
    grid = dict(tasks=["case1", str(task)], controllers=["online_learning"], seeds=[0], duration_s=0.4)
    first = run_batch(out=tmp_path / "b", workers=1, progress=False, **grid)
    assert first["trials_run"] == 2 and set(first["table"]) == {"case1", "mine"}
    task.write_text(text.replace("name: case1", "name: mine", 1).replace("tolerance_m:", "tolerance_m: 0.009  #", 1))
    second = run_batch(out=tmp_path / "b", workers=1, progress=False, **grid)
    assert second["trials_run"] == 1 and second["trials_reused"] == 1
    assert [t["task"] for t in second["trials"]] == ["case1", "mine"]  # the table holds the current grid only
    assert len(ResultStore(tmp_path / "b").keys()) == 3  # the old record of "mine" stays (a revert finds it again)


def test_bad_batch_options_are_one_line_errors(tmp_path, monkeypatch, capsys):
    from coiler.parallel import Runner

    monkeypatch.setitem(sys.modules, "ray", None)  # as if ray were not installed
    with pytest.raises(ConfigError, match="ray is not installed"):
        with Runner(2, backend="ray"):
            pass
    with pytest.raises(ConfigError, match="--address"):
        Runner(2, address="10.0.0.1:6379")
    assert main(["trials", "--tasks", "case1", "--controllers", "fkm", "--seeds", "1", "--workers", "0",
                 "--out", str(tmp_path / "x")]) == 2
    assert "--workers" in capsys.readouterr().err
    with pytest.raises(Exception, match="unknown controller"):
        plan_batch(["case1"], ["nope"], [0])
    assert len(plan_batch(["case1", "case1"], ["fkm"], [0, 0])) == 1  # given twice, run once
    other = tmp_path / "other.yaml"
    other.write_text(open(load_task("case1").source).read().replace("tolerance_m:", "tolerance_m: 0.009  #", 1))
    with pytest.raises(ConfigError, match="same name 'case1'"):
        plan_batch(["case1", str(other)], ["fkm"], [0])
