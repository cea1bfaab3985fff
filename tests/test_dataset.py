"""Dataset format: round trip, split by trajectory, the numpy converter (3D, two arms), one-line errors for bad
files; the synthetic generator: deterministic, inextensible, never overstretched, the gripper marker follows u."""

import json

import h5py
import numpy as np
import pytest

from coiler.core.config import load_named
from coiler.core.errors import DataError
from coiler.core.schemas import FiberConfig
from coiler.predictor import synthetic
from coiler.predictor.dataset import from_arrays, read_dataset, split_names, windows, write_dataset


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    cfg = load_named(FiberConfig, "fibers", "fiber_0p6")
    meta, trajs = synthetic.make_dataset(cfg, 8, 12, seed=3)
    path = write_dataset(tmp_path_factory.mktemp("ds") / "small.h5", meta, trajs)
    return path, meta, trajs


def test_round_trip_and_split_by_trajectory(small):
    path, meta, trajs = small
    ds = read_dataset(path)
    assert ds.meta == meta and set(ds.trajectories) == set(trajs)
    for name, tr in trajs.items():
        np.testing.assert_array_equal(ds.trajectories[name].keypoints_m, tr.keypoints_m)
    parts = [set(ds.split[p]) for p in ("train", "val", "test")]
    assert all(parts) and not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])
    assert set.union(*parts) == set(trajs)
    assert len(ds.sha256) == 64 and ds.n_samples() == 8 * 12


def test_split_is_70_15_15_and_seeded():
    names = [f"t{i}" for i in range(100)]
    sp = split_names(names, seed=1)
    assert [len(sp[p]) for p in ("train", "val", "test")] == [70, 15, 15]
    assert sp == split_names(names, seed=1) and sp != split_names(names, seed=2)


def test_pieces_of_one_rollout_share_a_split():
    names = [f"r{i}" + ("" if k == 0 else f"_{k}") for i in range(30) for k in range(3)]
    groups = {n: n.split("_")[0] for n in names}
    sp = split_names(names, seed=4, groups=groups)
    part_of = {n: p for p, ns in sp.items() for n in ns}
    assert sorted(part_of) == sorted(names)
    for i in range(30):
        assert len({part_of[n] for n in names if groups[n] == f"r{i}"}) == 1
    assert [len(sp[p]) for p in ("train", "val", "test")] == [3 * 22, 3 * 4, 3 * 4]  # 70/15/15 of the 30 rollouts


def test_confidence_and_rollout_round_trip(small, tmp_path):
    from dataclasses import replace

    _, meta, trajs = small
    name = sorted(trajs)[0]
    conf = np.ones(trajs[name].keypoints_m.shape[:2])
    conf[3, 5] = 0.0
    edited = dict(trajs)
    edited[name] = replace(trajs[name], keypoint_confidence=conf, rollout="rec7")
    ds = read_dataset(write_dataset(tmp_path / "conf.h5", meta, edited))
    np.testing.assert_array_equal(ds.trajectories[name].confidence(), conf)
    assert ds.trajectories[name].rollout == "rec7"
    other = sorted(trajs)[1]
    assert ds.trajectories[other].keypoint_confidence is None and ds.trajectories[other].rollout == ""
    w = windows(ds, [name], m=2, horizon=1)
    assert w.future_confidence.shape == (len(w), 1, 13) and w.future_confidence[0, 0, 5] == 0.0  # sample 3 = window 0's target
    bad = dict(trajs)
    bad[name] = replace(trajs[name], keypoint_confidence=conf * 2.0)
    with pytest.raises(DataError, match="'keypoint_confidence' must lie in"):
        write_dataset(tmp_path / "bad_conf.h5", meta, bad)


def test_windows_shapes(small):
    ds = read_dataset(small[0])
    w = windows(ds, ds.names("train"), m=2, horizon=3)
    assert w.history.shape[1:] == (3, 13, 2) and w.controls.shape[1:] == (3, 3) and w.future.shape[1:] == (3, 13, 2)
    tr = ds.trajectories[ds.names("train")[0]]
    np.testing.assert_array_equal(w.history[0], tr.keypoints_m[0:3])
    np.testing.assert_array_equal(w.future[0], tr.keypoints_m[3:6])


def test_converter_3d_two_arms(tmp_path):
    rng = np.random.default_rng(0)
    kp = [rng.normal(size=(20, 7, 3)) for _ in range(4)]
    u = [rng.normal(size=(20, 12)) for _ in range(4)]
    layout = [{"node": 0, "inputs": list(range(6)), "kind": "twist"}, {"node": 6, "inputs": list(range(6, 12)), "kind": "twist"}]
    meta, trajs = from_arrays(kp, u, 0.05, fixed_nodes=[], control_layout=layout)
    ds = read_dataset(write_dataset(tmp_path / "own.h5", meta, trajs))
    assert (ds.meta.N, ds.meta.d, ds.meta.n_u, ds.meta.driven_nodes) == (7, 3, 12, (0, 6))
    assert ds.trajectories["traj_00002"].gripper_pose.shape == (20, 2, 7)


def _corrupt(src, dst, edit):
    import shutil

    shutil.copy(src, dst)
    with h5py.File(dst, "a") as h5:
        edit(h5)
    return dst


def _first(h5):
    return h5["trajectories"][sorted(h5["trajectories"])[0]]


@pytest.mark.parametrize("edit, fragment", [
    (lambda h5: _first(h5).__delitem__("controls"), "missing dataset 'controls'"),
    (lambda h5: (_first(h5).__delitem__("keypoints_m"), _first(h5).create_dataset("keypoints_m", data=np.zeros((12, 13, 3)))), "'keypoints_m' has shape (12, 13, 3), expected (12, 13, 2)"),
    (lambda h5: _first(h5)["keypoints_true_m"].__setitem__((3, 4, 0), np.nan), "'keypoints_true_m' has NaN/inf (first at sample 3)"),
    (lambda h5: h5.attrs.__setitem__("N", 14), "expected (13, 14, 2)"),
    (lambda h5: h5.attrs.__setitem__("format_version", 99), "format_version 99 not supported"),
    (lambda h5: h5.attrs.__setitem__("format", "something-else"), "not a coiler-fiber-dataset file"),
    (lambda h5: h5.attrs.__setitem__("control_layout", json.dumps([{"node": 12, "inputs": [0, 1]}])), "must cover 0..2 exactly once"),
    (lambda h5: h5.attrs.__delitem__("dt_s"), "missing root attribute 'dt_s'"),
])
def test_bad_dataset_is_one_line_error(small, tmp_path, edit, fragment):
    bad = _corrupt(small[0], tmp_path / "bad.h5", edit)
    with pytest.raises(DataError) as info:
        read_dataset(bad)
    msg = str(info.value)
    assert fragment in msg and str(bad) in msg and "\n" not in msg


def test_not_hdf5_and_missing_file(tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file at all")
    with pytest.raises(DataError, match="not an HDF5 file"):
        read_dataset(junk)
    with pytest.raises(DataError, match="not found"):
        read_dataset(tmp_path / "nope.h5")


def test_synthetic_is_deterministic_inextensible_and_safe():
    cfg = load_named(FiberConfig, "fibers", "fiber_0p6")
    fib = synthetic.fiber_for(cfg)
    a = synthetic.simulate([fib] * 3, 40, seed=4)
    b = synthetic.simulate([fib] * 3, 40, seed=4)
    np.testing.assert_array_equal(a.keypoints_m, b.keypoints_m)
    kp = a.keypoints_true_m
    chord = np.linalg.norm(np.diff(kp, axis=2), axis=-1)
    assert chord.max() <= cfg.length_m / 12 * 1.002  # markers never further apart than their arc length
    assert np.linalg.norm(kp[:, :, -1], axis=-1).max() <= 0.9 * cfg.length_m
    np.testing.assert_allclose(np.diff(kp[:, :, -1], axis=1) / 0.1, a.controls[:, :-1, :2], atol=1e-9)
    assert np.all(kp[:, :, 0] == 0.0)  # the clip marker never moves


def test_collect_from_npz_cli(tmp_path, capsys):
    from coiler.cli import main

    rng = np.random.default_rng(1)
    npz = tmp_path / "mine.npz"
    layout = json.dumps([{"node": 4, "inputs": [0, 1, 2], "kind": "planar_twist"}])
    np.savez(npz, keypoints_m=rng.normal(size=(3, 10, 5, 2)), controls=rng.normal(size=(3, 10, 3)), dt_s=0.1,
             fixed_nodes=np.array([0]), control_layout=layout)
    out = tmp_path / "mine.h5"
    assert main(["collect", "--from-npz", str(npz), "--out", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (got["N"], got["d"], got["samples"], got["source"]) == (5, 2, 27, "numpy")
    np.savez(npz, keypoints_m=rng.normal(size=(3, 10, 5, 2)), dt_s=0.1)
    assert main(["collect", "--from-npz", str(npz), "--out", str(out)]) == 2
    assert "missing array 'controls'" in capsys.readouterr().err
