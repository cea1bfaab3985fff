"""Calibration: the camera pose is recovered from rendered ChArUco boards; failures and bad files are one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from perception_scene import TEST_CAMERA, Scene

from coiler.core.errors import CoilerError
from coiler.core.geometry import rotation_angle_deg
from coiler.sim_board import place_board
from perception.calibration import CalibrationError, estimate_camera_pose, load_calibration, save_calibration
from perception.camera_model import CameraPose, Intrinsics
from perception.config import BoardPlacement, load_perception_config

PLACEMENTS = [
    BoardPlacement(origin_m=(0.00, 0.62, 0.0002), yaw_rad=0.25),
    BoardPlacement(origin_m=(0.52, 0.62, 0.0002), yaw_rad=-0.25),
    BoardPlacement(origin_m=(0.00, -0.30, 0.0002), yaw_rad=-0.25),
    BoardPlacement(origin_m=(0.52, -0.30, 0.0002), yaw_rad=0.25),
]


@pytest.fixture(scope="module")
def shots():
    """One rendered image per board placement (the table visible), as `coiler calibrate` takes them."""
    cfg = load_perception_config().calibration.model_copy(update={"placements": PLACEMENTS})
    sc = Scene()
    images = []
    for placement in cfg.placements:
        board = place_board(sc.client, cfg.board, placement)
        images.append(sc.render()[0])
        board.remove()
    empty = sc.render()[0]
    sc.close()
    return cfg, images, empty


def _intrinsics():
    return Intrinsics.from_camera_config(TEST_CAMERA, (0.0, 0.0))


def test_recovers_known_camera_pose_within_1mm_and_0p1deg(shots):
    cfg, images, _ = shots
    res = estimate_camera_pose(images, _intrinsics(), cfg)
    truth = CameraPose.from_look_at(TEST_CAMERA.position_m, TEST_CAMERA.look_at_m, TEST_CAMERA.up)
    centre_err_mm = np.linalg.norm(res.pose.centre_m - truth.centre_m) * 1e3
    angle_deg = rotation_angle_deg(res.pose.rotation_tc, truth.rotation_tc)
    assert centre_err_mm < 1.0 and angle_deg < 0.1, (centre_err_mm, angle_deg)
    assert res.n_corners >= 60 and res.reprojection_rms_px < cfg.max_reprojection_error_px


def test_wrong_pixel_convention_is_visible_as_a_pose_error(shots):
    """A 1 px slip of the pixel convention is not harmless: the pose absorbs it as ≈ 1.2 m / f ≈ 2.5 mm of camera shift."""
    cfg, images, _ = shots
    res = estimate_camera_pose(images, Intrinsics.from_camera_config(TEST_CAMERA, (0.0, 1.0)), cfg)
    truth = CameraPose.from_look_at(TEST_CAMERA.position_m, TEST_CAMERA.look_at_m, TEST_CAMERA.up)
    assert np.linalg.norm(res.pose.centre_m - truth.centre_m) > 1.5e-3


def test_board_not_found_is_a_clear_error(shots):
    cfg, images, empty = shots
    with pytest.raises(CalibrationError, match="board not found in image 2"):
        estimate_camera_pose([images[0], images[1], empty, images[3]], _intrinsics(), cfg)


def test_reprojection_error_too_large_is_a_clear_error(shots):
    cfg, images, _ = shots
    strict = cfg.model_copy(update={"max_reprojection_error_px": 1e-4})
    with pytest.raises(CalibrationError, match="reprojection error .* exceeds max_reprojection_error_px"):
        estimate_camera_pose(images, _intrinsics(), strict)


def test_wrong_board_placement_is_caught_by_the_reprojection_check(shots):
    cfg, images, _ = shots
    moved = list(cfg.placements)
    moved[1] = BoardPlacement(origin_m=(0.55, 0.62, 0.0002), yaw_rad=-0.25)  # told 3 cm off where it really lay
    with pytest.raises(CalibrationError, match="reprojection error"):
        estimate_camera_pose(images, _intrinsics(), cfg.model_copy(update={"placements": moved}))


def test_image_count_must_match_placements(shots):
    cfg, images, _ = shots
    with pytest.raises(CalibrationError, match="3 images for 4 board placements"):
        estimate_camera_pose(images[:3], _intrinsics(), cfg)


def test_save_load_round_trip(tmp_path, shots):
    cfg, images, _ = shots
    res = estimate_camera_pose(images, _intrinsics(), cfg)
    path = save_calibration(tmp_path / "sub" / "calibration.json", res, command="coiler calibrate --out x")
    back = load_calibration(path)
    np.testing.assert_allclose(back.pose.rotation_tc, res.pose.rotation_tc)
    np.testing.assert_allclose(back.pose.translation_tc_m, res.pose.translation_tc_m)
    assert back.intrinsics == res.intrinsics and back.n_corners == res.n_corners
    doc = json.loads(path.read_text())
    assert doc["command"] == "coiler calibrate --out x" and doc["created_utc"]


def _good_doc():
    return {
        "format": "coiler-camera-calibration", "version": 1,
        "rotation_tc": np.eye(3).tolist(), "translation_tc_m": [0.0, 0.0, 1.0],
        "intrinsics": {"fx_px": 500, "fy_px": 500, "cx_px": 320, "cy_px": 240, "width_px": 640, "height_px": 480, "pixel_offset_px": [0, 1]},
        "reprojection_rms_px": 0.1, "n_corners": 40,
    }


@pytest.mark.parametrize(
    "body, fragment",
    [
        (None, "calibration file not found"),
        ("{not json", "not a readable JSON"),
        ("[1, 2]", "field 'format'"),
        (dict(_good_doc(), version=7), "field 'version'"),
        ({k: v for k, v in _good_doc().items() if k != "rotation_tc"}, "field 'rotation_tc': missing"),
        (dict(_good_doc(), rotation_tc=[[1, 0], [0, 1]]), "must be 3×3"),
        (dict(_good_doc(), rotation_tc=(2 * np.eye(3)).tolist()), "not a rotation matrix"),
        (dict(_good_doc(), translation_tc_m=["a", 0, 1]), "malformed field value"),
    ],
)
def test_bad_calibration_file_is_a_one_line_error(tmp_path, body, fragment):
    path = tmp_path / "calibration.json"
    if body is not None:
        path.write_text(body if isinstance(body, str) else json.dumps(body))
    with pytest.raises(CoilerError) as info:
        load_calibration(path)
    msg = str(info.value)
    assert fragment in msg and str(path) in msg and "\n" not in msg
