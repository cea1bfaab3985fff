"""`coiler calibrate` and `coiler bench perception` on the simulated rig (short runs), and start-up errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from coiler.cli import main
from coiler.core.config import config_root, load_named
from coiler.core.errors import CoilerError
from coiler.core.schemas import FiberConfig
from perception.calibration import load_calibration
from perception.sensor import MarkerSensor


def _last_json(capsys) -> dict:
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1])


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("calib") / "calibration.json"
    assert main(["calibrate", "--out", str(path), "--json"]) == 0
    return path


def test_calibrate_recovers_the_rig_camera_pose(calibration_file, capsys):
    """The estimate from the rendered board images vs the pose the rig renders from: within 1 mm / 0.1°."""
    assert main(["calibrate", "--out", str(calibration_file), "--json"]) == 0
    fig = _last_json(capsys)
    assert fig["sim_centre_error_mm"] < 1.0 and fig["sim_rotation_error_deg"] < 0.1, fig
    assert fig["n_corners"] >= 60 and fig["reprojection_rms_px"] < 0.5
    calib = load_calibration(calibration_file)
    np.testing.assert_allclose(calib.pose.centre_m, fig["camera_centre_m"], atol=1e-4)


def test_calibrate_fails_clearly_when_the_board_is_not_in_view(tmp_path, capsys):
    doc = yaml.safe_load((config_root() / "perception.yaml").read_text())
    doc["calibration"]["placements"] = [{"origin_m": [3.0, 3.0, 0.0002], "yaw_rad": 0.0}]  # off the table, out of view
    cfg = tmp_path / "perception.yaml"
    cfg.write_text(yaml.safe_dump(doc))
    out = tmp_path / "calibration.json"
    assert main(["calibrate", "--perception", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "board not found in image 0" in err[-1]
    assert not out.exists()


def test_bench_runs_short_and_keeps_identities(calibration_file, capsys):
    assert main(["bench", "perception", "--frames", "15", "--calibration", str(calibration_file), "--json"]) == 0
    fig = _last_json(capsys)
    for key in ("median_error_mm", "p95_error_mm", "ordering_errors", "occluded_frames", "ms_per_frame_median"):
        assert key in fig
    assert fig["frames"] == 15 and fig["lost_frames"] == 0 and fig["ordering_errors"] == 0
    assert fig["median_error_mm"] < 1.0 and fig["p95_error_mm"] < 3.0, fig


def test_sensor_start_up_with_a_missing_calibration_is_one_line(tmp_path):
    fiber = load_named(FiberConfig, "fibers", "fiber_0p6")
    with pytest.raises(CoilerError) as info:
        MarkerSensor.from_files(tmp_path / "nope.json", fiber, (0.0, 0.0))
    assert "calibration file not found" in str(info.value) and "\n" not in str(info.value)


def test_sensor_refuses_a_calibration_made_for_other_intrinsics(calibration_file):
    from sim_rig.rig import load_camera_config

    fiber = load_named(FiberConfig, "fibers", "fiber_0p6")
    camera = load_camera_config()
    assert MarkerSensor.from_files(calibration_file, fiber, (0.0, 0.0), camera=camera).n == 13
    other = camera.model_copy(update={"fx_px": camera.fx_px * 1.1})
    with pytest.raises(CoilerError, match="recalibrate"):
        MarkerSensor.from_files(calibration_file, fiber, (0.0, 0.0), camera=other)


def test_bench_with_a_corrupt_calibration_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "calibration.json"
    bad.write_text("{ this is not json")
    assert main(["bench", "perception", "--frames", "2", "--calibration", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) >= 1 and "not a readable JSON calibration file" in err[-1]


def test_truth_pose_convention_matches_the_rig_camera():
    """The pose `coiler calibrate` compares against is the one the rig renders with (same look-at convention)."""
    from coiler.core.geometry import look_at_rotation
    from perception.camera_model import CameraPose
    from sim_rig.rig import load_camera_config

    cam = load_camera_config()
    pose = CameraPose.from_look_at(cam.position_m, cam.look_at_m, cam.up)
    np.testing.assert_allclose(pose.rotation_tc, look_at_rotation(cam.position_m, cam.look_at_m, cam.up), atol=1e-12)
    np.testing.assert_allclose(pose.centre_m, cam.position_m, atol=1e-12)


@pytest.mark.parametrize("fiber_name", ["fiber_0p6", "fiber_1p0"])
def test_rig_frame_keypoints_against_truth(calibration_file, fiber_name):
    """A rig frame through the calibrated sensor, against the rig's true marker positions (xy and, from depth, z)."""
    from sim_rig.rig import SimRig

    with SimRig.from_names(fiber_name) as rig:
        rig.reset(0)
        frame, truth = rig.capture(), rig.truth().keypoints_m
        gripper = rig.tcp_pose().position_m[None]  # (1, 3): the one arm's TCP
        sensor = MarkerSensor.from_files(calibration_file, rig.fiber_config, rig.config.clip_position_m, camera=rig.camera_config)
        kp = sensor.step((frame,), gripper)
        err_mm = np.linalg.norm(kp.positions_m - truth[:, :2], axis=1) * 1e3
        assert kp.status.value in ("ok", "degraded") and np.median(err_mm) < 1.0 and err_mm.max() < 3.0, err_mm.round(2)
        cfg = sensor.cfg.model_copy(update={"output_dims": 3})
        kp3 = MarkerSensor(cfg, load_calibration(calibration_file), sensor.tracker.spacing_m, (0.0, 0.0)).step((frame,), gripper)
        seen = kp3.confidence > 0
        assert np.all(np.abs(kp3.positions_m[seen, 2] - truth[seen, 2]) < 0.003), (kp3.positions_m[:, 2] - truth[:, 2]).round(4)
