"""`coiler collect --source rig`: datasets from the simulated rig are valid, never overstretch the fiber, and the
default path records what the perception stack saw (not the rig's truth)."""

import numpy as np
import pytest

from coiler.cli import main
from coiler.predictor.dataset import read_dataset
from coiler.predictor.rig_collect import _segments


def _check_rig_dataset(ds, length_m):
    assert ds.meta.N == 13 and ds.meta.d == 2 and ds.meta.n_u == 3 and ds.meta.source == "sim_rig"
    for tr in ds.trajectories.values():
        reach = np.linalg.norm(tr.keypoints_true_m[:, -1] - tr.keypoints_true_m[:, 0], axis=1)
        assert reach.max() < 0.97 * length_m  # never taut (the loop's protective-stop threshold); the guard aims at 0.88 L
        np.testing.assert_allclose(tr.keypoints_true_m[:, 0], 0.0, atol=1e-3)  # the clip stays put


def test_rig_collection_with_noise_model(tmp_path):
    out = tmp_path / "rig.h5"
    assert main(["collect", "--source", "rig", "--perception", "noise", "--fiber", "fiber_0p6", "--samples", "60",
                 "--seed", "1", "--out", str(out)]) == 0
    ds = read_dataset(out)
    _check_rig_dataset(ds, 0.6)
    for tr in ds.trajectories.values():
        noise = tr.keypoints_m - tr.keypoints_true_m
        assert 2e-4 < noise.std() < 1e-3  # perceived = truth + 0.5 mm noise
        np.testing.assert_array_equal(tr.confidence(), 1.0)


def test_rig_collection_through_the_camera_and_marker_sensor(tmp_path, monkeypatch):
    monkeypatch.setenv("COILER_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "cam.h5"
    assert main(["collect", "--source", "rig", "--fiber", "fiber_0p6", "--samples", "40", "--traj-len", "20",
                 "--seed", "2", "--workers", "1", "--out", str(out)]) == 0
    ds = read_dataset(out)
    _check_rig_dataset(ds, 0.6)
    assert "MarkerSensor" in ds.meta.perception
    assert len(list((tmp_path / "cache" / "calibration").glob("camera_*.json"))) == 1  # calibrated from board images, cached
    err = np.concatenate([np.linalg.norm(t.keypoints_m - t.keypoints_true_m, axis=-1).ravel() for t in ds.trajectories.values()])
    # perceived, not copied: sub-millimetre but never exactly the truth (perception bench: median ~0.3 mm)
    assert 5e-5 < np.median(err) < 1.5e-3 and np.percentile(err, 99) < 5e-3
    for name, tr in ds.trajectories.items():
        c = tr.confidence()
        assert c.shape == tr.keypoints_m.shape[:2] and np.all((c >= 0) & (c <= 1))
        assert tr.rollout.startswith("traj_") and name.startswith(tr.rollout)


def test_parallel_collection_writes_the_same_dataset_bytes(tmp_path, monkeypatch):
    import hashlib

    digests = []
    for workers in ("1", "2"):
        folder = tmp_path / f"w{workers}"
        folder.mkdir()
        monkeypatch.chdir(folder)  # the same relative --out: the recorded command line is the same
        assert main(["collect", "--source", "rig", "--perception", "noise", "--samples", "30", "--traj-len", "10",
                     "--seed", "4", "--workers", workers, "--out", "data.h5"]) == 0
        digests.append(hashlib.sha256((folder / "data.h5").read_bytes()).hexdigest())
    assert digests[0] == digests[1]
    ds = read_dataset(tmp_path / "w2" / "data.h5")
    assert sorted(ds.trajectories) == ["traj_00000", "traj_00001", "traj_00002"]
    assert "--workers" not in ds.meta.command


def test_lost_ticks_cut_a_recording_into_long_enough_pieces():
    lost = [False] * 12 + [True] + [False] * 5 + [True, True] + [False] * 10
    assert _segments(lost, 10) == [(0, 12), (20, 30)]
    assert _segments(lost, 3) == [(0, 12), (13, 18), (20, 30)]
    assert _segments([True] * 4, 1) == []


def test_unknown_perception_mode_is_a_one_line_error():
    from coiler.core.config import load_named
    from coiler.core.errors import CoilerError
    from coiler.core.schemas import FiberConfig
    from coiler.predictor.rig_collect import collect_rig

    with pytest.raises(CoilerError, match="perception must be"):
        collect_rig(load_named(FiberConfig, "fibers", "fiber_0p6"), 1, 5, seed=0, perception="lidar")
