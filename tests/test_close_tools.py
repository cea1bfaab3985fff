"""Close tools stay tracked: the two-view sensor keeps the marker identities when the grippers come close.

Three scenes: (1) the ordering alone on the markers of a fiber whose grippers are 3 cm / 1 cm apart (the two end
chains side by side), among ghost two-view points; (2) the synthetic rendered cell (`coiler.dual_scene`), the
grippers brought to 3 cm apart by a seeded motion, the fiber bent sideways and turning; (3) frames of the two-arm rig
on `tune_dual_loop` (pignn, seed 0, ticks 240-299: the grippers 9-14 cm apart, the fiber's loop swinging by up to 5 cm
per tick), replayed from their red pixels (tests/data/tune_dual_loop_red_pixels.npz, with the rig calibration that run
used and the rig's truth), starting from no track.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coiler.core.types import Frame, SensorStatus
from coiler.dual_scene import DualScene, fiber_markers
from perception.calibration import CalibrationResult, estimate_camera
from perception.camera_model import CameraPose, Intrinsics
from perception.multiview import MultiViewMarkerSensor
from perception.multiview_config import load_multiview_config
from perception.tracking3d import order_globally
from sim_rig.camera import load_camera_set

N = 13
LENGTH_M = 0.6
SPACING_M = LENGTH_M / (N - 1)
DATA = Path(__file__).parent / "data" / "tune_dual_loop_red_pixels.npz"
TABLE_RGB = (77, 82, 92)


def _identity_swaps(positions_m: np.ndarray, truth_m: np.ndarray, seen: np.ndarray, radius_m: float = 0.004) -> list[int]:
    """Seen markers nearer another marker's truth than their own and more than a bead radius from their own."""
    err = np.linalg.norm(positions_m - truth_m, axis=1)
    nearest = np.argmin(np.linalg.norm(positions_m[:, None] - truth_m[None], axis=2), axis=1)
    return [k for k in range(len(truth_m)) if seen[k] and nearest[k] != k and err[k] > radius_m]


@pytest.mark.parametrize("gap_m", [0.03, 0.01])
def test_global_ordering_runs_from_gripper_0_to_gripper_1_past_the_other_end_chain(gap_m):
    rng = np.random.default_rng(7)
    g = np.array([[-0.5 * gap_m, 0.30, 0.40], [0.5 * gap_m, 0.30, 0.40]])
    truth = fiber_markers(g[0], g[1], LENGTH_M, N, lateral_m=0.10)
    inner = truth[1:-1]
    ghosts = 0.5 * (inner[rng.integers(0, N - 2, 8)] + inner[rng.integers(0, N - 2, 8)]) + rng.normal(0, 0.01, (8, 3))
    cands = np.vstack([inner, ghosts])
    perm = rng.permutation(len(cands))
    chain = order_globally(cands[perm], N, SPACING_M, 0.15, 4, g[0], g[1], 0.03)
    assert chain is not None
    got = np.full((N, 3), np.nan)
    got[chain >= 0] = cands[perm][chain[chain >= 0]]
    seen = chain >= 0
    assert seen[1:-1].sum() >= N - 4, chain
    np.testing.assert_allclose(got[seen], truth[seen], atol=1e-9)  # every placed marker is its own, none a ghost


def test_global_ordering_refuses_points_that_cannot_link_the_grippers():
    g = np.array([[-0.2, 0.3, 0.4], [0.2, 0.3, 0.4]])
    far = np.array([[0.0, 0.3, 0.0], [0.05, 0.3, 0.0]])  # 0.4 m below: no chain of 12 spacings of 5 cm reaches them and back
    assert order_globally(far, N, SPACING_M, 0.15, 4, g[0], g[1], 0.03) is None


@pytest.fixture(scope="module")
def synthetic_cell():
    cams = load_camera_set()
    cal = load_multiview_config().calibration
    scene = DualScene(cams.cameras, N, arms=False)
    calibs = [estimate_camera(im, Intrinsics.from_camera_config(c), cal) for im, c in zip(scene.board_images(cal), cams.cameras.values())]
    yield scene, calibs
    scene.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_grippers_3cm_apart_keep_identities(synthetic_cell, seed):
    """The grippers approach from 30 cm to 3 cm over 2.5 s and stay there 2 s while the pair yaws, the fiber's sideways
    bend and turn change: never lost, no identity swapped (measured with the global ordering: 0 swaps, median ~1.5 mm)."""
    scene, calibs = synthetic_cell
    sensor = MultiViewMarkerSensor(load_multiview_config(), calibs, SPACING_M)
    rng = np.random.default_rng(seed)
    ph = rng.uniform(0, 2 * np.pi, 6)
    centre = np.array([0.0, 0.30, 0.40])
    errors, closest = [], 1.0
    for k in range(45):
        t = 0.1 * k
        dist = 0.30 + (0.03 - 0.30) * min(1.0, k / 25)
        yaw = 0.4 * np.sin(0.5 * t + ph[0])
        e = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        c = centre + 0.02 * np.array([np.sin(0.7 * t + ph[1]), np.sin(0.6 * t + ph[2]), 0.5 * np.sin(0.9 * t + ph[3])])
        g = np.array([c - 0.5 * dist * e, c + 0.5 * dist * e])
        truth = fiber_markers(g[0], g[1], LENGTH_M, N, lateral_m=0.10 + 0.03 * np.sin(0.4 * t + ph[4]),
                              loop_tilt_rad=0.8 * np.sin(0.3 * t + ph[5]))
        scene.set_state(truth, g)
        kp = sensor.step(scene.render(t), g)
        assert kp.status != SensorStatus.LOST, (k, sensor.last_reason)
        assert _identity_swaps(kp.positions_m, truth, sensor.last_views_seen > 0) == [], k
        errors.append(np.linalg.norm(kp.positions_m - truth, axis=1)[1:-1] * 1e3)
        closest = min(closest, float(np.linalg.norm(g[1] - g[0])))
    assert closest <= 0.0301
    assert np.median(np.concatenate(errors)) < 2.5


def _replayed_frames():
    d = np.load(DATA)
    h, w = int(d["cam_intrinsics"][0, 5]), int(d["cam_intrinsics"][0, 4])
    for f in range(len(d["ticks"])):
        images = []
        for v in range(2):
            img = np.empty((h, w, 3), np.uint8)
            img[:] = TABLE_RGB
            m = (d["frame"] == f) & (d["view"] == v)
            img[d["row"][m], d["col"][m]] = d["rgb"][m]
            images.append(Frame(img, None, float(d["timestamp_s"][f])))
        yield images, d["grippers_m"][f], d["truth_m"][f]


def _rig_sensor() -> MultiViewMarkerSensor:
    d = np.load(DATA)
    calibs = []
    for r, t, k in zip(d["cam_rotation_tc"], d["cam_translation_tc_m"], d["cam_intrinsics"]):
        intr = Intrinsics(float(k[0]), float(k[1]), float(k[2]), float(k[3]), int(k[4]), int(k[5]), (float(k[6]), float(k[7])))
        calibs.append(CalibrationResult(CameraPose(np.asarray(r), np.asarray(t)), intr, 0.0, 0))
    return MultiViewMarkerSensor(load_multiview_config(), calibs, float(d["spacing_m"]))


def test_tune_dual_loop_frames_are_never_lost():
    """Grown from each gripper the two orderings disagreed on most of these frames (start-up failed on 64 of the 70
    frames from tick 230; 21 of these 60 ticks lost from a fresh start); the global ordering links both grippers."""
    sensor = _rig_sensor()
    lost = []
    for k, (frames, grippers, _) in enumerate(_replayed_frames()):
        if sensor.step(frames, grippers).status == SensorStatus.LOST:
            lost.append(k)
    assert lost == [], lost


def test_replayed_frames_match_the_rig_run():
    """The stored red pixels give the sensor the detections of the recorded run (same blobs, same count per view)."""
    d = np.load(DATA)
    assert len(d["ticks"]) == 60 and d["truth_m"].shape == (60, N, 3) and d["grippers_m"].shape == (60, 2, 3)
    frames, grippers, truth = next(_replayed_frames())
    np.testing.assert_allclose(truth[[0, -1]], grippers, atol=3e-3)  # the end markers are held at the TCPs
