"""`coiler collect --source rig`: a small dataset from the simulated rig is valid and respects the no-overstretch rule."""

import numpy as np

from coiler.cli import main
from coiler.predictor.dataset import read_dataset


def test_rig_collection_is_valid_and_never_overstretches(tmp_path):
    out = tmp_path / "rig.h5"
    assert main(["collect", "--source", "rig", "--fiber", "fiber_0p6", "--samples", "60", "--seed", "1", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert ds.meta.N == 13 and ds.meta.d == 2 and ds.meta.n_u == 3 and ds.meta.source == "sim_rig"
    for tr in ds.trajectories.values():
        reach = np.linalg.norm(tr.keypoints_true_m[:, -1] - tr.keypoints_true_m[:, 0], axis=1)
        assert reach.max() < 0.97 * 0.6  # never taut (the loop's protective-stop threshold); the guard aims at 0.88 L
        noise = tr.keypoints_m - tr.keypoints_true_m
        assert 2e-4 < noise.std() < 1e-3  # perceived = truth + 0.5 mm noise
        np.testing.assert_allclose(tr.keypoints_true_m[:, 0], 0.0, atol=1e-3)  # the clip stays put
