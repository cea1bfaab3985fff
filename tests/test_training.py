"""Training and the CLI chain on tiny data: α, β follow eq 14 and are logged, same seed → same model, the
network learns (beats 'stay' on 1 step), and collect → train → export → eval-model → bench predictor run end to end."""

import json

import numpy as np
import pytest
import torch

from coiler.cli import main
from coiler.core.config import load_named
from coiler.core.schemas import FiberConfig
from coiler.predictor import synthetic
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset, write_dataset
from coiler.predictor.train import load_checkpoint, train


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    cfg = load_named(FiberConfig, "fibers", "fiber_0p6")
    meta, trajs = synthetic.make_dataset(cfg, 7, 25, seed=2)
    return write_dataset(tmp_path_factory.mktemp("train") / "tiny.h5", meta, trajs)


def _tiny(epochs=2, physics=True):
    pc = load_named(PredictorConfig, "predictor", "tiny")
    tc = pc.training.model_copy(update={"epochs": epochs, "physics": pc.training.physics.model_copy(update={"enabled": physics})})
    return pc.model_copy(update={"training": tc})


def test_alpha_beta_logged_and_deterministic(data, tmp_path):
    ds = read_dataset(data)
    a = train(ds, _tiny(), tmp_path / "a", progress=False)
    b = train(ds, _tiny(), tmp_path / "b", progress=False)
    assert a.best_val_cm == b.best_val_cm
    phys = [e for e in a.log if e["physics"]]
    assert phys and all(0.0 <= e["alpha"] <= 1.0 and abs(e["alpha"] + e["beta"] - 1.0) < 1e-6 for e in phys)
    ma, *_ = load_checkpoint(a.checkpoint)
    mb, *_ = load_checkpoint(b.checkpoint)
    for pa, pb in zip(ma.state_dict().values(), mb.state_dict().values()):
        assert torch.equal(pa, pb)


def test_pignn_is_selected_among_physics_epochs(data, tmp_path):
    cfg = _tiny(epochs=3)
    tc = cfg.training.model_copy(update={"physics": cfg.training.physics.model_copy(update={"warmup_epochs": 2})})
    res = train(read_dataset(data), cfg.model_copy(update={"training": tc}), tmp_path, progress=False)
    assert res.best_epoch == 3 and [e["physics"] for e in res.log] == [False, False, True]


@pytest.mark.parametrize("residual, horizon", [("incremental", 1), ("rollout", 3)])
def test_hidden_markers_are_not_labels(data, tmp_path, residual, horizon):
    """A marker the sensor did not see (confidence 0) does not count: garbage in its fill-in changes nothing."""
    from dataclasses import replace

    pc = _tiny()
    ph = pc.training.physics.model_copy(update={"residual": residual, "rollout_steps": max(horizon, 2)})
    pc = pc.model_copy(update={"training": pc.training.model_copy(update={"physics": ph})})
    ds = read_dataset(data)
    clean, junk = dict(ds.trajectories), dict(ds.trajectories)
    for name in ds.names("train"):
        tr = ds.trajectories[name]
        conf = np.ones(tr.keypoints_m.shape[:2])
        conf[-horizon, 4:7] = 0.0  # with windows of `horizon` steps this sample is only ever a one-step target
        kp = tr.keypoints_m.copy()
        kp[-horizon, 4:7] += 0.05
        clean[name] = replace(tr, keypoint_confidence=conf)
        junk[name] = replace(tr, keypoint_confidence=conf, keypoints_m=kp)
    a = train(replace(ds, trajectories=clean), pc, tmp_path / "a", progress=False)
    b = train(replace(ds, trajectories=junk), pc, tmp_path / "b", progress=False)
    ma, *_ = load_checkpoint(a.checkpoint)
    mb, *_ = load_checkpoint(b.checkpoint)
    for k, v in ma.state_dict().items():
        torch.testing.assert_close(v, mb.state_dict()[k], rtol=0, atol=0)
    c = train(replace(ds, trajectories={n: replace(t, keypoint_confidence=None) if n in junk else t for n, t in junk.items()}),
              pc, tmp_path / "c", progress=False)
    assert c.best_val_cm != a.best_val_cm  # the same garbage with confidence 1 does change the model


def test_rollout_residual_trains_and_is_deterministic(data, tmp_path):
    pc = _tiny(epochs=2)
    ph = pc.training.physics.model_copy(update={"residual": "rollout", "rollout_steps": 3})
    pc = pc.model_copy(update={"training": pc.training.model_copy(update={"physics": ph})})
    ds = read_dataset(data)
    a = train(ds, pc, tmp_path / "a", progress=False)
    b = train(ds, pc, tmp_path / "b", progress=False)
    phys = [e for e in a.log if e["physics"]]
    assert phys and all(np.isfinite(e["loss_p"]) and 0.0 < e["alpha"] < 1.0 for e in phys)
    assert a.best_val_cm == b.best_val_cm
    ref = train(ds, _tiny(epochs=2, physics=False), tmp_path / "c", progress=False)
    assert ref.best_val_cm != a.best_val_cm  # the physics term changed the training


def test_network_learns(data, tmp_path):
    from coiler.predictor.baselines import Stay
    from coiler.predictor.dataset import windows
    from coiler.predictor.evaluate import rollout_errors

    ds = read_dataset(data)
    res = train(ds, _tiny(epochs=6, physics=False), tmp_path, progress=False)
    model, *_ = load_checkpoint(res.checkpoint)
    win = windows(ds, ds.names("test"), 2, horizon=1)
    ours = rollout_errors(model, win, 0.1)["err1_cm"]
    stay = rollout_errors(Stay(13, 2, 3), win, 0.1)["err1_cm"]
    assert ours < 0.8 * stay


def _cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out.strip().splitlines()[-1])


def test_cli_chain(tmp_path, capsys):
    ds = tmp_path / "d.h5"
    got = _cli(capsys, "collect", "--samples", "90", "--traj-len", "15", "--seed", "1", "--out", str(ds), "--json")
    assert got["samples"] == 90 and got["N"] == 13
    unt = tmp_path / "u.h5"
    _cli(capsys, "collect", "--samples", "45", "--traj-len", "15", "--seed", "2", "--length-m", "0.8", "--stiffness-scale", "2",
         "--friction", "0.6", "--no-randomize", "--out", str(unt), "--json")
    runs = tmp_path / "runs"
    got = _cli(capsys, "train", "--data", str(ds), "--config", "tiny", "--epochs", "1", "--variants", "pignn,no_physics",
               "--fractions", "0.5", "--out", str(runs), "--export", "--quiet", "--json")
    assert set(got["runs"]) == {"pignn_f0.5", "no_physics_f0.5"}
    model = tmp_path / "pignn.pt"
    got = _cli(capsys, "export", "--checkpoint", str(runs / "pignn_f0.5.ckpt"), "--out", str(model), "--no-pt2", "--json")
    assert got["N"] == 13 and got["physics_loss"] is True
    got = _cli(capsys, "eval-model", "--data", str(ds), "--pignn", str(model), "--no-physics", str(runs / "no_physics_f0.5.pt"),
               "--fractions-dir", str(runs), "--untrained-data", str(unt), "--json")
    for name in ("pignn", "no_physics", "stay", "constant_velocity"):
        assert {"err1_cm", "err10_cm"} <= set(got["predictors"][name]) and got["predictors"][name]["err1_cm"] >= 0
        assert {"err1_cm", "err10_cm"} <= set(got["untrained_fiber"][name])
    assert set(got["data_fraction"]) == {"0.5"} and "no_physics" in got["data_fraction"]["0.5"]
    got = _cli(capsys, "bench", "predictor", "--model", str(model), "--iterations", "20", "--warmup", "5", "--json")
    assert got["forward_ms_median"] > 0 and got["jacobian_ms_median"] > 0 and got["threads"] == 1


def test_cli_bad_dataset_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"nope")
    assert main(["train", "--data", str(bad), "--config", "tiny"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("coiler: error:") and "not an HDF5 file" in err and "\n" not in err


def test_eval_model_refuses_dataset_with_other_n(tmp_path, capsys):
    from coiler.predictor.dataset import from_arrays
    from coiler.predictor.export import default_model_path

    rng = np.random.default_rng(0)
    meta, trajs = from_arrays(rng.normal(size=(3, 30, 5, 2)), rng.normal(size=(3, 30, 3)), 0.1, [0],
                              [{"node": 4, "inputs": [0, 1, 2], "kind": "planar_twist"}])
    path = write_dataset(tmp_path / "n5.h5", meta, trajs)
    model = default_model_path("fiber_0p6")
    assert main(["eval-model", "--data", str(path), "--pignn", str(model), "--no-physics", str(model)]) == 2
    err = capsys.readouterr().err.strip()
    assert "model has N = 13 but dataset" in err and "has N = 5" in err and "\n" not in err


def test_epoch_schedule_counts_passes_over_the_full_training_split():
    from coiler.predictor.config import TrainConfig, epoch_schedule

    full = TrainConfig(epochs=14, patience=4)
    assert epoch_schedule(full) == (14, 3, 4)
    assert epoch_schedule(full.model_copy(update={"data_fraction": 0.1})) == (140, 30, 40)
    assert epoch_schedule(full.model_copy(update={"data_fraction": 0.01, "max_epochs": 70})) == (70, 15, 20)  # capped
    assert epoch_schedule(full.model_copy(update={"data_fraction": 0.1, "scale_epochs": False})) == (14, 3, 4)
