"""The two-camera 3D marker sensor on rendered scenes: calibration of both views, 3D error against the known curve,
ordering from gripper 0 to gripper 1, a marker hidden in one view / in both, triangulation, bad input."""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from coiler.core.errors import ConfigError
from coiler.core.geometry import rotation_angle_deg
from coiler.core.interfaces import KeypointSensor
from coiler.core.types import Frame, SensorStatus
from coiler.dual_scene import DualScene, fiber_markers
from perception.calibration import estimate_camera
from perception.camera_model import CameraPose, Intrinsics, PinholeCamera
from perception.multiview import MultiViewMarkerSensor
from perception.multiview_config import load_multiview_config
from perception.triangulation import refine, reprojection_errors, triangulate_dlt
from sim_rig.camera import load_camera_set

CAL = load_multiview_config().calibration
N = 13
LENGTH_M = 0.6
SPACING_M = LENGTH_M / (N - 1)
GRIPPERS = np.array([[-0.21, 0.30, 0.35], [0.21, 0.31, 0.33]])
ELBOWS_UP = np.array([[0.0, -0.3, 1.0], [0.0, -0.3, 1.0]])


@pytest.fixture(scope="module")
def cell():
    """The cell's two cameras (configs/cameras_dual.yaml), calibrated from rendered board images; the scene stays open."""
    cams = load_camera_set()
    scene = DualScene(cams.cameras, N, arms=False)
    calibs = [
        estimate_camera(images, Intrinsics.from_camera_config(c), CAL)
        for images, c in zip(scene.board_images(CAL), cams.cameras.values())
    ]
    yield cams, scene, calibs
    scene.close()


def _sensor(calibs) -> MultiViewMarkerSensor:
    return MultiViewMarkerSensor(load_multiview_config(), calibs, SPACING_M)


def _occluder(scene: DualScene, view: int, target_m: np.ndarray, fraction: float = 0.5) -> int:
    """A grey box on the ray from camera `view` to target_m (at `fraction` of the way): hides it in that view only."""
    centre = np.asarray(scene.cameras[view].config.position_m)
    at = centre + fraction * (target_m - centre)
    vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.012, 0.012, 0.012], rgbaColor=[0.5, 0.5, 0.55, 1], physicsClientId=scene.client)
    return p.createMultiBody(0, -1, vs, list(at), physicsClientId=scene.client)


def _assert_ordered(kp, truth):
    nearest = np.argmin(np.linalg.norm(kp.positions_m[:, None, :] - truth[None, :, :], axis=2), axis=1)
    assert nearest.tolist() == list(range(N)), nearest


def test_both_cameras_are_calibrated_from_the_board_images(cell):
    cams, _, calibs = cell
    for calib, cfg in zip(calibs, cams.cameras.values()):
        truth = CameraPose.from_look_at(cfg.position_m, cfg.look_at_m, cfg.up)
        centre_mm = np.linalg.norm(calib.pose.centre_m - truth.centre_m) * 1e3
        # intrinsics and pose estimated together (measured 1.6 / 1.0 mm, 0.08 / 0.05 deg, focal lengths < 0.9 px off)
        assert centre_mm < 2.5 and rotation_angle_deg(calib.pose.rotation_tc, truth.rotation_tc) < 0.15, (centre_mm,)
        assert abs(calib.intrinsics.fx_px - cfg.fx_px) < 1.5 and abs(calib.intrinsics.fy_px - cfg.fy_px) < 1.5
        assert calib.reprojection_rms_px < CAL.max_reprojection_error_px


@pytest.mark.parametrize("shape", [
    {},  # a plain hanging arc
    {"lateral_m": 0.05, "loop_radius_m": 0.04, "loop_tilt_rad": 0.9},  # bent sideways with an out-of-plane coil turn
])
def test_hanging_fiber_is_found_in_3d_and_ordered_from_gripper_0(cell, shape):
    _, scene, calibs = cell
    truth = fiber_markers(GRIPPERS[0], GRIPPERS[1], LENGTH_M, N, **shape)
    if shape:  # the coil turn leaves the vertical plane through the grippers by several centimetres
        e = np.cross([0.0, 0.0, 1.0], GRIPPERS[1] - GRIPPERS[0])
        assert np.abs((truth - GRIPPERS[0]) @ (e / np.linalg.norm(e))).max() > 0.04
    scene.set_state(truth, GRIPPERS)
    sensor = _sensor(calibs)
    for _ in range(2):
        kp = sensor.step(scene.render(), GRIPPERS)
    assert kp.positions_m.shape == (N, 3) and kp.status == SensorStatus.OK, sensor.last_reason
    err_mm = np.linalg.norm(kp.positions_m - truth, axis=1)[1:-1] * 1e3
    assert np.median(err_mm) < 1.5 and err_mm.max() < 4.0, err_mm
    _assert_ordered(kp, truth)
    assert (sensor.last_views_seen[1:-1] == 2).all() and np.all(kp.confidence[1:-1] > 0.5)
    # the ends are hidden in the grippers: placed at the TCPs, confidence 0
    assert np.allclose(kp.positions_m[[0, -1]], GRIPPERS) and np.all(kp.confidence[[0, -1]] == 0.0)


def test_gripper_order_follows_the_given_grippers(cell):
    """Swap which gripper is 'gripper 0': the same image gives the reversed order."""
    _, scene, calibs = cell
    truth = fiber_markers(GRIPPERS[0], GRIPPERS[1], LENGTH_M, N, lateral_m=0.05)
    scene.set_state(truth, GRIPPERS)
    kp = _sensor(calibs).step(scene.render(), GRIPPERS[::-1])
    _assert_ordered(kp, truth[::-1])


def _track_then_hide(cell, views_hidden: tuple[int, ...], k: int = 6):
    _, scene, calibs = cell
    truth = fiber_markers(GRIPPERS[0], GRIPPERS[1], LENGTH_M, N, lateral_m=0.04, loop_radius_m=0.03, loop_tilt_rad=0.5)
    sensor = _sensor(calibs)
    shift = np.array([0.002, 0.0, 0.0])
    for i in range(3):  # tracking a slowly moving fiber
        scene.set_state(truth + i * shift, GRIPPERS + i * shift)
        sensor.step(scene.render(), GRIPPERS + i * shift)
    now = truth + 3 * shift
    scene.set_state(now, GRIPPERS + 3 * shift)
    boxes = [_occluder(scene, v, now[k]) for v in views_hidden]
    try:
        frames = scene.render()
        kp = sensor.step(frames, GRIPPERS + 3 * shift)
    finally:
        for b in boxes:
            p.removeBody(b, physicsClientId=scene.client)
    return sensor, kp, now, k


@pytest.mark.parametrize("view", [0, 1])
def test_marker_hidden_in_one_view_is_still_found_with_low_confidence(cell, view):
    sensor, kp, truth, k = _track_then_hide(cell, (view,))
    assert sensor.last_views_seen[k] == 1, sensor.last_views_seen
    assert 0.0 < kp.confidence[k] <= load_multiview_config().tracking.single_view_confidence
    assert kp.status == SensorStatus.DEGRADED
    assert np.linalg.norm(kp.positions_m[k] - truth[k]) < 5e-3
    _assert_ordered(kp, truth)


def test_marker_hidden_in_both_views_is_filled_in_with_confidence_0(cell):
    sensor, kp, truth, k = _track_then_hide(cell, (0, 1))
    assert sensor.last_views_seen[k] == 0 and kp.confidence[k] == 0.0
    assert kp.status == SensorStatus.DEGRADED and str(k) in sensor.last_reason
    assert np.linalg.norm(kp.positions_m[k] - truth[k]) < 10e-3  # between its neighbours, from the remembered shape
    others = np.delete(np.arange(1, N - 1), k - 1)
    assert np.linalg.norm(kp.positions_m[others] - truth[others], axis=1).max() < 4e-3


def test_triangulation_recovers_exact_points_and_refinement_lowers_the_reprojection_error():
    cams_cfg = load_camera_set().cameras.values()
    cams = [PinholeCamera(Intrinsics.from_camera_config(c), CameraPose.from_look_at(c.position_m, c.look_at_m, c.up)) for c in cams_cfg]
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.3, 0.1, 0.05], [0.3, 0.5, 0.45], size=(50, 3))
    uv = np.stack([c.project(pts) for c in cams])
    assert np.abs(triangulate_dlt(cams, uv) - pts).max() < 1e-9
    noisy = uv + rng.normal(0.0, 0.3, uv.shape)
    dlt = triangulate_dlt(cams, noisy)
    ref = refine(cams, dlt, noisy, 3)
    assert np.sum(reprojection_errors(cams, ref, noisy) ** 2) < np.sum(reprojection_errors(cams, dlt, noisy) ** 2)
    one = noisy.copy()
    one[1, :5] = np.nan  # seen in one view only: no point
    assert np.isnan(triangulate_dlt(cams, one)[:5]).all()


def test_bad_frames_give_lost_never_an_exception(cell):
    _, scene, calibs = cell
    sensor = _sensor(calibs)
    good = scene.render()
    kp = sensor.step(good[:1], GRIPPERS)
    assert kp.status == SensorStatus.LOST and "frames for 2" in sensor.last_reason
    bad = [Frame(rgb=np.zeros((10, 10, 3), np.uint8), depth_m=None, timestamp_s=0.0)] * 2
    assert sensor.step(bad, GRIPPERS).status == SensorStatus.LOST
    truth = fiber_markers(GRIPPERS[0], GRIPPERS[1], LENGTH_M, N)
    scene.set_state(truth, GRIPPERS)
    assert sensor.step(scene.render(), None).status == SensorStatus.LOST  # nothing to order from
    assert "gripper 0" in sensor.last_reason


def test_camera_set_needs_an_overhead_camera_and_nothing_else(tmp_path):
    bad = tmp_path / "cams.yaml"
    bad.write_text(json.dumps({"cameras": {"side": load_camera_set().cameras["overhead"].model_dump()}}))
    with pytest.raises(ConfigError, match="overhead"):
        load_camera_set(bad)
    bad.write_text(json.dumps({"cameras": {"overhead": load_camera_set().cameras["overhead"].model_dump()}, "calibration": {}}))
    with pytest.raises(ConfigError, match="calibration"):
        load_camera_set(bad)


def test_protocols():
    from perception.sensor import MarkerSensor

    assert issubclass(MultiViewMarkerSensor, KeypointSensor)  # one sensor interface: several views
    assert issubclass(MarkerSensor, KeypointSensor)  # and one view


def test_bench_dual_prints_its_figures_and_refuses_planar_only_options(capsys):
    from coiler.cli import main

    assert main(["bench", "perception", "--cell", "dual", "--scene", "synthetic", "--frames", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["cell"] == "dual" and out["scene"] == "synthetic" and out["frames"] == 4
    assert out["ordering_errors"] == 0 and out["median_error_mm"] < 1.5
    for key in ("p95_error_mm", "ms_per_frame_median", "calibration_oblique_centre_error_mm"):
        assert key in out
    assert main(["bench", "perception", "--cell", "dual", "--no-gripper-hint"]) == 2


def test_sensor_needs_two_calibrated_views(cell):
    _, _, calibs = cell
    with pytest.raises(ConfigError, match="at least 2 calibrated views"):
        MultiViewMarkerSensor(load_multiview_config(), calibs[:1], SPACING_M)
