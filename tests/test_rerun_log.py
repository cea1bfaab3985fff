"""`coiler run --rerun` records every tick into run.rrd; read back with the Rerun SDK it holds the documented entities,
one entry per tick, and the same figures as ticks.jsonl. `coiler view` reads it; a missing SDK is a one-line error."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from coiler.cli import main
from coiler.core.errors import DataError

PER_TICK = {
    "/camera/image", "/camera/image/keypoints/perceived", "/camera/image/keypoints/true", "/camera/image/keypoints/target",
    "/table/keypoints/perceived", "/table/keypoints/true", "/table/gripper", "/table/gripper_measured", "/table/twist",
    "/twist/vx_m_s", "/twist/vy_m_s", "/twist/wz_rad_s", "/metrics/shape_error_cm", "/metrics/e_p_cm2",
    "/status/controller", "/status/sensor", "/timings/render_ms", "/timings/perceive_ms", "/timings/control_ms",
    "/controller/mpc_status", "/controller/iterations", "/controller/cost", "/timings/motion_ms", "/timings/physics_ms", "/timings/ctrl_predict_ms", "/timings/ctrl_plan_ms", "/timings/compute_ms",
    # the loop's collection between ticks and the loop thread's CPU time (coiler.hot_path, coiler.loop)
    "/timings/gc_ms", "/timings/perceive_cpu_ms", "/timings/decision_cpu_ms",
}
STATIC = {"/table", "/table/keypoints/target"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (optional extra coiler[viz])")
    runs = tmp_path_factory.mktemp("runs")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["run", "--task", "case1", "--duration", "1.2", "--rerun", "--runs", str(runs), "--json"])
    assert code == 1  # 1.2 s is too short to succeed: exit 1, the run folder and recording are written all the same
    out = json.loads(buf.getvalue().strip().splitlines()[-1])
    run_dir = Path(out["run_dir"])
    ticks = [json.loads(line) for line in (run_dir / "ticks.jsonl").read_text().splitlines()]
    return out, run_dir, ticks


def test_recording_has_every_entity_once_per_tick(recorded):
    from coiler.rerun_log import read_recording

    out, run_dir, ticks = recorded
    assert out["rerun_path"] == str(run_dir / "run.rrd")
    entities = read_recording(out["rerun_path"])
    assert len(ticks) == 12
    assert set(entities) == PER_TICK | STATIC
    for entity in PER_TICK:
        assert entities[entity] == list(range(len(ticks))), entity
    assert all(entities[e] == [] for e in STATIC)


def test_recorded_values_are_the_ticks(recorded):
    from rerun.chunk import RrdReader

    out, _, ticks = recorded
    got = {}
    for chunk in RrdReader(out["rerun_path"]).stream():
        if chunk.entity_path == "/metrics/shape_error_cm":
            b = chunk.to_record_batch()
            got.update(zip(b.column("tick").to_pylist(), (v[0] for v in b.column("Scalars:scalars").to_pylist())))
        if chunk.entity_path == "/table/keypoints/perceived":
            b = chunk.to_record_batch()
            for k, pts in zip(b.column("tick").to_pylist(), b.column("Points3D:positions").to_pylist()):
                np.testing.assert_allclose(np.asarray(pts)[:, :2], ticks[k]["keypoints_m"], atol=1e-6)  # float32 storage
    assert sorted(got) == list(range(len(ticks)))
    np.testing.assert_allclose([got[k] for k in sorted(got)], [100 * t["shape_error_m"] for t in ticks], rtol=1e-6)


def test_view_reads_the_recording_without_a_display(recorded, monkeypatch, capsys):
    out, run_dir, ticks = recorded
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    capsys.readouterr()
    assert main(["view", str(run_dir), "--json"]) == 0
    view = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert view["ticks"] == len(ticks) and view["entities"] == len(PER_TICK | STATIC)
    assert view["opened"] is False and "--web" in view["how"]


def test_view_of_a_folder_without_recording_exits_2(tmp_path, capsys):
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (optional extra coiler[viz])")
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no Rerun recording" in err and len(err.splitlines()) == 1


def test_missing_sdk_is_a_one_line_error(monkeypatch):
    from coiler.rerun_log import import_rerun

    monkeypatch.setitem(sys.modules, "rerun", None)  # as if rerun-sdk were not installed
    with pytest.raises(DataError, match=r"pip install -e '\.\[viz\]'"):
        import_rerun()
