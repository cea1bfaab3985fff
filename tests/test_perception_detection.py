"""Detection + back-projection against truth on rendered frames; bad frames give 'lost', never an exception."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from perception_scene import BEAD_Z_M, TEST_CAMERA, Scene, true_calibration, wavy_fiber

from coiler.core.interfaces import KeypointSensor
from coiler.core.types import Frame, SensorStatus
from perception.camera_model import CameraPose, Intrinsics, PinholeCamera
from perception.config import load_perception_config
from perception.sensor import MarkerSensor

SPACING_M = 0.05  # 0.6 m fiber, 13 markers


@pytest.fixture(scope="module")
def scene():
    sc = Scene()
    truth = wavy_fiber(13, SPACING_M, 0.3, 0.0)
    sc.add_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
    yield sc
    sc.close()


def _sensor(dims: int = 2) -> MarkerSensor:
    cfg = load_perception_config()
    if dims != 2:
        cfg = cfg.model_copy(update={"output_dims": dims})
    return MarkerSensor(cfg, true_calibration(), SPACING_M, (0.0, 0.0))


def test_sensor_satisfies_protocol():
    assert isinstance(_sensor(), KeypointSensor)


def test_projection_and_back_projection_are_inverse():
    cam = PinholeCamera(Intrinsics.from_camera_config(TEST_CAMERA, (0.0, 1.0)), CameraPose.from_look_at(TEST_CAMERA.position_m, TEST_CAMERA.look_at_m, TEST_CAMERA.up))
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-0.1, 1.0, 50), rng.uniform(-0.5, 0.5, 50), np.full(50, 0.004)])
    uv = cam.project(pts)
    np.testing.assert_allclose(cam.back_project(uv, 0.004), pts, atol=1e-9)
    # the optical axis passes through the look-at point at the principal point (measured coords = ideal − offset)
    np.testing.assert_allclose(cam.project(np.array([TEST_CAMERA.look_at_m])), [[319.5, 238.5]], atol=1e-9)
    depth = (pts @ cam.pose.rotation_tc.T + cam.pose.translation_tc_m)[:, 2]
    np.testing.assert_allclose(cam.at_depth(uv, depth), pts, atol=1e-9)


@pytest.mark.parametrize("phase", [0.0, 1.3, 2.6])
def test_rendered_markers_back_project_within_a_millimetre(scene, phase):
    truth = wavy_fiber(13, SPACING_M, 0.35, phase)
    scene.move_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
    rgb, depth = scene.render()
    sensor = _sensor()
    kp = sensor.step((Frame(rgb, depth, 1.5),))
    assert kp.status == SensorStatus.OK, sensor.last_reason
    assert kp.positions_m.shape == (13, 2) and kp.timestamp_s == 1.5
    err_mm = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
    assert np.median(err_mm) < 0.8 and err_mm.max() < 2.0, err_mm.round(2)  # 1 px ≈ 2.5 mm here
    np.testing.assert_array_equal(kp.confidence, np.ones(13))
    # order: each estimate is nearest to its own true marker
    nearest = np.argmin(np.linalg.norm(kp.positions_m[:, None] - truth[None], axis=2), axis=1)
    np.testing.assert_array_equal(nearest, np.arange(13))


def test_three_d_output_uses_depth(scene):
    truth = wavy_fiber(13, SPACING_M, 0.2, 0.5)
    lifted = np.column_stack([truth, np.full(13, BEAD_Z_M)])
    lifted[6:9, 2] += 0.03  # three beads lifted 3 cm off the table
    scene.move_beads(lifted)
    rgb, depth = scene.render()
    kp = _sensor(dims=3).step((Frame(rgb, depth, 0.0),))
    assert kp.status == SensorStatus.OK and kp.positions_m.shape == (13, 3)
    err_mm = np.linalg.norm(kp.positions_m - lifted, axis=1) * 1e3
    assert err_mm.max() < 3.0, err_mm.round(2)


def test_a_box_hiding_three_markers_gives_degraded_with_zero_confidence(scene):
    truth = wavy_fiber(13, SPACING_M, 0.3, 0.0)
    scene.move_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
    sensor = _sensor()
    rgb, depth = scene.render()
    assert sensor.step((Frame(rgb, depth, 0.0),)).status == SensorStatus.OK
    centre = truth[6]
    box = scene.add_box([centre[0], centre[1], 0.03], [0.07, 0.04, 0.01])  # an "arm" just above markers 5..7
    try:
        rgb, depth = scene.render()
    finally:
        scene.remove(box)
    kp = sensor.step((Frame(rgb, depth, 0.1),))
    assert kp.status == SensorStatus.DEGRADED
    hidden = np.nonzero(kp.confidence == 0)[0].tolist()
    assert hidden == [5, 6, 7]
    err_mm = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
    assert err_mm.max() < 1.5, err_mm.round(2)  # filled in from the previous shape (static fiber: exact)


@pytest.mark.parametrize(
    "frame",
    [
        Frame(np.zeros((480, 640, 3), np.uint8), None, 0.0),  # black
        Frame(np.zeros((0, 0, 3), np.uint8), None, 0.0),  # empty
        Frame(np.zeros((240, 320, 3), np.uint8), None, 0.0),  # wrong size
        Frame(np.zeros((480, 640), np.uint8), None, 0.0),  # no channels
        Frame(np.full((480, 640, 3), 0.5, np.float32), None, 0.0),  # wrong dtype
        Frame(None, None, 0.0),  # no image at all
        "not a frame",
    ],
)
def test_bad_frames_are_lost_not_exceptions(frame):
    kp = _sensor().step((frame,))
    assert kp.status == SensorStatus.LOST
    assert kp.positions_m.shape == (13, 2) and np.all(kp.confidence == 0)


def test_red_table_full_of_blobs_is_lost_not_garbage():
    rng = np.random.default_rng(3)
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[rng.random((480, 640)) < 0.02] = (255, 0, 0)  # salt noise in the marker colour
    kp = _sensor().step((Frame(rgb, None, 0.0),))
    assert kp.status == SensorStatus.LOST


def test_touching_beads_are_split_into_two_detections():
    """Where the fiber crosses itself two beads can touch: one blob of twice the area is split in two."""
    sc = Scene()
    try:
        rng = np.random.default_rng(7)
        for trial in range(4):
            c = np.array([rng.uniform(0.1, 0.6), rng.uniform(-0.3, 0.3)])
            ang = rng.uniform(0, np.pi)
            half = 0.0036 * np.array([np.cos(ang), np.sin(ang)])  # centres 7.2 mm apart: the 8 mm beads overlap
            pair = np.array([c - half, c + half])
            if trial == 0:
                sc.add_beads(np.column_stack([pair, np.full(2, BEAD_Z_M)]))
            else:
                sc.move_beads(np.column_stack([pair, np.full(2, BEAD_Z_M)]))
            rgb, _ = sc.render()
            sensor = _sensor()
            n_blobs = cv2.connectedComponents(sensor.detector.mask(rgb), connectivity=8)[0] - 1
            assert n_blobs == 1  # one merged blob in the image ...
            det = sensor.detector.detect(rgb)
            assert len(det) == 2, (trial, det.area_px)  # ... split into the two beads
            xy = sensor.camera.back_project(det.uv_px, BEAD_Z_M)[:, :2]
            d = np.linalg.norm(xy[:, None] - pair[None], axis=2)
            assert d.min(axis=0).max() < 0.0025, (trial, d.round(4))
    finally:
        sc.close()


def test_rendered_sequence_keeps_identities_while_a_box_sweeps_over_three_markers():
    """A moving fiber rendered frame by frame; an 'arm' box slides along it hiding up to 3 consecutive markers."""
    sc = Scene(table=False)
    try:
        sensor = _sensor()
        truth = wavy_fiber(13, SPACING_M, 0.3, 0.0)
        sc.add_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
        box = None
        for t in range(24):
            truth = wavy_fiber(13, SPACING_M, 0.3, 0.04 * t)
            sc.move_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
            if box is not None:
                sc.remove(box)
                box = None
            if 6 <= t < 18:  # 12 cm long box (hides 2–3 markers) moving along the fiber by 1 cm per frame
                c = truth[3] + (truth[9] - truth[3]) * (t - 6) / 12
                box = sc.add_box([c[0], c[1], 0.03], [0.06, 0.03, 0.01])
            rgb, depth = sc.render()
            kp = sensor.step((Frame(rgb, depth, 0.1 * t),))
            err = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
            seen = kp.confidence > 0
            assert kp.status != SensorStatus.LOST, (t, sensor.last_reason)
            full = kp.confidence == 1.0
            assert np.all(err[full] < 2.0), (t, err.round(2))
            assert np.all(err[seen] < 3.0), (t, err.round(2))  # partly hidden beads: biased centroid, confidence < 1
            assert np.all(err[~seen] < 6.0), (t, err.round(2))
            if 8 <= t < 18:
                assert 2 <= int((~seen).sum()) <= 3 and kp.status == SensorStatus.DEGRADED, (t, np.nonzero(~seen)[0])
    finally:
        sc.close()


def test_camera_noise_does_not_break_detection(scene):
    """Pixel noise (σ = 12 grey levels, a poor camera) leaves the detections and their accuracy as they were."""
    truth = wavy_fiber(13, SPACING_M, 0.35, 1.3)
    scene.move_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
    rgb, depth = scene.render()
    noisy = np.clip(rgb + np.random.default_rng(0).normal(0.0, 12.0, rgb.shape), 0, 255).astype(np.uint8)
    kp = _sensor().step((Frame(noisy, depth, 0.0),))
    assert kp.status == SensorStatus.OK
    err_mm = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
    assert np.median(err_mm) < 0.8 and err_mm.max() < 2.0, err_mm.round(2)


def test_one_black_frame_is_lost_and_tracking_resumes(scene):
    truth = wavy_fiber(13, SPACING_M, 0.3, 0.2)
    scene.move_beads(np.column_stack([truth, np.full(13, BEAD_Z_M)]))
    rgb, depth = scene.render()
    sensor = _sensor()
    assert sensor.step((Frame(rgb, depth, 0.0),)).status == SensorStatus.OK
    lost = sensor.step((Frame(np.zeros_like(rgb), depth, 0.1),))
    assert lost.status == SensorStatus.LOST and lost.timestamp_s == 0.1 and "no markers" in sensor.last_reason
    again = sensor.step((Frame(rgb, depth, 0.2),))
    assert again.status == SensorStatus.OK
    assert np.linalg.norm(again.positions_m - truth, axis=1).max() < 2e-3


def test_lifted_beads_are_placed_by_depth_and_a_fiber_off_the_table_is_lost(scene):
    """2D output: beads 3 cm up are placed by their depth (the table plane would be off by ~1 cm); 8 cm up → lost."""
    truth = wavy_fiber(13, SPACING_M, 0.2, 0.5)
    sensor = _sensor()
    for lift_m, expect in ((0.03, SensorStatus.OK), (0.08, SensorStatus.LOST)):
        lifted = np.column_stack([truth, np.full(13, BEAD_Z_M)])
        lifted[1:4, 2] += lift_m  # far from the optical axis: the plane would be off by ~1 cm
        scene.move_beads(lifted)
        rgb, depth = scene.render()
        kp = sensor.step((Frame(rgb, depth, 0.0),))
        assert kp.status == expect, sensor.last_reason
        if expect == SensorStatus.OK:
            err_mm = np.linalg.norm(kp.positions_m - truth, axis=1) * 1e3
            assert err_mm.max() < 3.0, err_mm.round(2)
            plane_only = sensor.camera.back_project(sensor.camera.project(lifted[1:4]), BEAD_Z_M)[:, :2]
            assert np.linalg.norm(plane_only - truth[1:4], axis=1).min() > 0.005  # what ignoring depth would cost
        else:
            assert "above the table" in sensor.last_reason
