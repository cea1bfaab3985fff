"""Real recordings in (`coiler import`), the deform protocol (`coiler eval-model --protocol deform`) and the model's
kinematic driven markers; the DEFORM recordings themselves are read, when present, from $COILER_DEFORM_DIR or else the
data folder beside the checkout (shared/data/deform next to the repository); absent, that test is skipped."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from coiler.cli import main
from coiler.core.errors import ConfigError, DataError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import read_dataset, write_dataset
from coiler.predictor.evaluate import deform_errors, deform_rollout
from coiler.predictor.recordings import RecordedFiber, convert, end_groups, parse_nodes, resample
from coiler.predictor.train import build_model

DEFORM = Path(os.environ.get("COILER_DEFORM_DIR") or Path(__file__).resolve().parents[2] / "shared" / "data" / "deform")
REST = np.array([0.02, 0.10, 0.09, 0.11, 0.10, 0.08, 0.02])  # irregular spacing, N = 8, 0.52 m


def _recording(T: int, moving_ends: tuple[bool, bool], seed: int) -> np.ndarray:
    """(T, N, 3) a rigid chain along x with irregular spacing (so its rest lengths are exact): both ends moving =
    a smooth translation; one end moving = a rotation about z through the other (still) end."""
    rng = np.random.default_rng(seed)
    s = np.concatenate([[0.0], np.cumsum(REST)])
    base = np.stack([s, np.zeros_like(s), 0.5 + 0.0 * s], axis=1)
    t = np.arange(T)[:, None, None] / T
    phase = rng.uniform(0, 6)
    if all(moving_ends):
        return base[None] + 0.1 * np.sin(2 * np.pi * t + phase) * np.array([0.3, 1.0, 0.5])
    pivot = base[-1] if moving_ends[0] else base[0]
    a = 0.3 * np.sin(2 * np.pi * t[:, :, 0] + phase)  # (T, 1)
    rel = base - pivot
    rot = np.stack([np.cos(a) * rel[:, 0] - np.sin(a) * rel[:, 1], np.sin(a) * rel[:, 0] + np.cos(a) * rel[:, 1],
                    np.broadcast_to(rel[:, 2], a.shape[:1] + rel[:, 2].shape)], axis=-1)
    return pivot + rot


@pytest.fixture()
def npz(tmp_path):
    x = np.stack([_recording(300, (True, True), 0), _recording(300, (True, False), 1), _recording(300, (False, True), 2),
                  _recording(300, (True, True), 3)])
    path = tmp_path / "rec.npz"
    np.savez(path, positions_m=x.astype(np.float32), rate_hz=np.float64(100.0), file_ids=np.array([7, 8, 9, 10]))
    return path, x


def _import(path, out, *extra):
    return main(["import", "--positions", str(path), "--driven", "0,1,-2,-1", "--out", str(out), "--split", "train", *extra])


def test_import_controls_rest_lengths_resampling_names(npz, tmp_path):
    path, x = npz
    assert _import(path, tmp_path / "d.h5") == 0
    ds = read_dataset(tmp_path / "d.h5")
    m = ds.meta
    assert (m.N, m.d, m.n_u, m.dt_s) == (8, 3, 12, 0.1) and m.driven_nodes == (0, 1, 6, 7)
    assert m.fiber["physical"] == "unknown"  # no --fiber: marked, not defaulted
    np.testing.assert_allclose(m.rest_lengths_m, REST, rtol=1e-5)  # measured, irregular, kept
    assert m.gravity_m_s2 == (0.0, 0.0, -9.80665)
    assert sorted(t.file_id for t in ds.trajectories.values()) == ["10", "7", "8", "9"]
    assert sorted(ds.split["train"]) == sorted(ds.trajectories) and ds.split["test"] == []
    tr = ds.trajectories["rec_8"]
    np.testing.assert_allclose(tr.keypoints_m, x[1, ::10], atol=1e-6)  # 100 Hz -> 10 Hz: every 10th sample
    assert tr.resampled_from_hz == 100.0
    # controls are the driven markers' velocities: integrating them reproduces the driven markers exactly
    u = tr.controls[:-1].reshape(-1, 4, 3)
    np.testing.assert_allclose(tr.keypoints_m[:-1, [0, 1, 6, 7]] + 0.1 * u, tr.keypoints_m[1:, [0, 1, 6, 7]], atol=1e-9)
    assert tr.driven_nodes == (0, 1) and ds.trajectories["rec_9"].driven_nodes == (6, 7)  # still end detected
    assert ds.trajectories["rec_7"].driven_nodes == (0, 1, 6, 7)


def test_import_with_fiber_file_and_json_split(npz, tmp_path):
    path, _ = npz
    fiber = tmp_path / "cable.yaml"
    fiber.write_text("name: cable\nbending_stiffness_nm2: 5.0e-5\nmass_per_length_kg_m: 0.25\n")
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"train": ["7", "8"], "val": ["9"], "test": ["10"]}))
    out = tmp_path / "d.h5"
    assert main(["import", "--positions", str(path), "--driven", "0,1,-2,-1", "--fiber", str(fiber), "--split", str(split),
                 "--rate-hz", "20", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert ds.split == {"train": ["rec_7", "rec_8"], "val": ["rec_9"], "test": ["rec_10"]}
    assert ds.meta.fiber["bending_stiffness_nm2"] == 5e-5 and ds.meta.fiber["physical"] == "estimated"
    assert ds.meta.dt_s == pytest.approx(0.05) and ds.trajectories["rec_7"].keypoints_m.shape[0] == 60


def _one_line_exit_2(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err and "Traceback" not in err, err


def test_import_refuses_bad_input(npz, tmp_path, capsys):
    path, x = npz
    out = str(tmp_path / "d.h5")
    mm = tmp_path / "mm.npz"  # millimetres given as metres: a 520 m cable
    np.savez(mm, positions_m=(x * 1000).astype(np.float32), rate_hz=100.0)
    _one_line_exit_2(capsys, ["import", "--positions", str(mm), "--driven", "0,-1", "--out", out], "millimetres given as metres")
    _one_line_exit_2(capsys, ["import", "--positions", str(path), "--driven", "1,-1", "--fixed", "0", "--out", out],
                     "'fixed' marker 0 moves")
    still = tmp_path / "still.json"
    still.write_text(json.dumps({"7": [0, 1]}))  # recording 7 moves both ends: declaring its far end still is refused
    _one_line_exit_2(capsys, ["import", "--positions", str(path), "--driven", "0,1,-2,-1", "--driven-per-recording", str(still),
                              "--out", out], "declared still, moves")
    _one_line_exit_2(capsys, ["import", "--positions", str(path), "--driven", "0,-1", "--rate-hz", "200", "--out", out],
                     "upsampling is refused")
    _one_line_exit_2(capsys, ["import", "--positions", str(path), "--driven", "0,99", "--out", out], "marker 99 outside")
    bad = tmp_path / "bad.npz"
    np.savez(bad, positions=x, rate_hz=100.0)
    _one_line_exit_2(capsys, ["import", "--positions", str(bad), "--driven", "0,-1", "--out", out], "missing array 'positions_m'")
    nan = x.copy()
    nan[2, 40, 3, 1] = np.nan
    np.savez(bad, positions_m=nan, rate_hz=100.0)
    _one_line_exit_2(capsys, ["import", "--positions", str(bad), "--driven", "0,-1", "--out", out], "recording 2 at sample 40")
    fiber = tmp_path / "f.yaml"
    fiber.write_text("name: cable\nbending_stiffness_nm2: 5.0e-5\n")  # ρA missing: incomplete, refused
    _one_line_exit_2(capsys, ["import", "--positions", str(path), "--driven", "0,-1", "--fiber", str(fiber), "--out", out],
                     "mass_per_length_kg_m")
    assert not Path(out).exists()


def test_physics_refuses_unknown_parameters(npz, tmp_path):
    path, _ = npz
    assert _import(path, tmp_path / "d.h5") == 0
    from coiler.predictor.train import train

    ds = read_dataset(tmp_path / "d.h5")
    cfg = PredictorConfig.model_validate({"training": {"epochs": 1, "physics": {"enabled": True, "warmup_epochs": 0}}})
    with pytest.raises(DataError, match="unknown"):
        train(ds, cfg, tmp_path / "runs", progress=False)
    # the same data without the physics term trains (nothing about the cable is needed)
    res = train(ds, cfg.model_copy(update={"training": cfg.training.model_copy(update={
        "physics": cfg.training.physics.model_copy(update={"enabled": False})})}), tmp_path / "runs", progress=False)
    assert res.checkpoint.is_file()


def test_helpers():
    assert parse_nodes("0,1,-2,-1", 13, "--driven") == [0, 1, 11, 12]
    with pytest.raises(ConfigError):
        parse_nodes("0,0", 13, "--driven")
    assert end_groups([0, 1, 11, 12]) == [[0, 1], [11, 12]]
    x = np.arange(30, dtype=float).reshape(10, 1, 3)
    np.testing.assert_allclose(resample(x, 10.0, 4.0)[:, 0, 0], np.arange(0, 0.9, 0.25) * 30)  # linear, 0.25 s grid over 0..0.9 s
    with pytest.raises(ValueError):
        RecordedFiber(name="x")


def test_old_files_still_read(tmp_path):
    from coiler.core.config import load_named
    from coiler.core.schemas import FiberConfig
    from coiler.predictor import synthetic

    meta, trajs = synthetic.make_dataset(load_named(FiberConfig, "fibers", "fiber_0p6"), 3, 5, seed=1)
    ds = read_dataset(write_dataset(tmp_path / "old.h5", meta, trajs))
    assert ds.meta.rest_lengths_m == () and ds.meta.gravity_m_s2 == ()
    assert all(t.driven_nodes is None and t.file_id == "" for t in ds.trajectories.values())


def test_rest_lengths_are_validated(npz, tmp_path):
    path, x = npz
    meta, trajs, split = convert(x, 100.0, ["a", "b", "c", "d"], [0, 7], where="t")
    bad = meta.__class__(**{**meta.__dict__, "rest_lengths_m": (0.1, -0.1, 0.1, 0.1, 0.1, 0.1, 0.1)})
    with pytest.raises(DataError, match="positive"):
        write_dataset(tmp_path / "x.h5", bad, trajs, split)
    short = meta.__class__(**{**meta.__dict__, "rest_lengths_m": (0.1, 0.1)})
    with pytest.raises(DataError, match="expected 7 segment lengths"):
        write_dataset(tmp_path / "x.h5", short, trajs, split)


# ------------------------------------------------------------------------------------ model and protocol
@pytest.fixture()
def dataset(npz, tmp_path):
    path, _ = npz
    assert _import(path, tmp_path / "d.h5") == 0
    return read_dataset(tmp_path / "d.h5")


def test_kinematic_driven_markers_follow_their_control_exactly(dataset):
    model = build_model(dataset.meta, PredictorConfig()).eval()
    tr = dataset.trajectories["rec_7"]
    h = torch.as_tensor(tr.keypoints_m[:3], dtype=torch.float32)
    u = torch.as_tensor(tr.controls[2], dtype=torch.float32)
    v, J = model.predict_with_jacobian(h, u)
    np.testing.assert_allclose(v[[0, 1, 6, 7]].detach().numpy(), u.view(4, 3).numpy(), atol=1e-7)
    Jd = J.detach().view(8, 3, 12)[[0, 1, 6, 7]]
    np.testing.assert_array_equal(Jd.reshape(12, 12).numpy(), np.eye(12, dtype=np.float32))
    scripted = torch.jit.script(model)
    v2, J2 = scripted.predict_with_jacobian(h, u)
    assert torch.equal(v2, v) and torch.equal(J2, J)
    # arc-length feature from the measured rest lengths
    arc = model.node_static[:8, -1].numpy()
    np.testing.assert_allclose(arc, np.concatenate([[0], np.cumsum(REST)]) / REST.sum(), rtol=1e-6)


class _Oracle:
    """Predicts the recorded next state (looked up by the current one): deform_l1 must be 0."""

    def __init__(self, rec: torch.Tensor, dt: float):
        self.rec, self.dt = rec, dt

    def batched(self, history, control):
        x = history[:, -1]
        d = ((self.rec[None] - x[:, None]) ** 2).sum((-1, -2))  # (B, T)
        t = d.argmin(dim=1)
        nxt = self.rec[torch.clamp(t + 1, max=self.rec.shape[0] - 1)]
        return (nxt - x) / self.dt, torch.zeros(x.shape[0], x.shape[1] * x.shape[2], control.shape[1])


def test_deform_protocol_scores_the_whole_recording(dataset):
    from coiler.predictor.baselines import Stay

    meta = dataset.meta
    names = ["rec_7"]
    tr = dataset.trajectories["rec_7"]
    oracle = _Oracle(torch.as_tensor(tr.keypoints_m, dtype=torch.float32), meta.dt_s)
    assert deform_errors(oracle, dataset, names, 2)["deform_l1_cm"] < 1e-4
    # "stay": free markers frozen at x(m), driven markers from the recording -> the error by hand
    fig = deform_errors(Stay(meta.N, meta.d, meta.n_u), dataset, names, 2)
    x = tr.keypoints_m
    pred = np.repeat(x[2:3], len(x), axis=0)
    pred[:, [0, 1, 6, 7]] = x[:, [0, 1, 6, 7]]
    pred[:3] = x[:3]  # the given history
    assert fig["deform_l1_cm"] == pytest.approx(100 * np.abs(pred[3:] - x[3:]).mean(), rel=1e-5)
    out = deform_rollout(Stay(meta.N, meta.d, meta.n_u), x[None], tr.controls[None], [0, 1, 6, 7], 2, meta.dt_s)
    np.testing.assert_allclose(out[0], pred, atol=1e-6)


def test_eval_model_deform_cli(dataset, tmp_path, capsys):
    from coiler.predictor.export import export_torchscript, make_metadata

    ds = dataset
    meta, trajs = ds.meta, ds.trajectories
    split = {"train": ["rec_7", "rec_8"], "val": ["rec_9"], "test": ["rec_10"]}
    path = write_dataset(tmp_path / "s.h5", meta, trajs, split)
    cfg = PredictorConfig()
    model = build_model(meta, cfg).eval()
    pt = export_torchscript(model, make_metadata(model, meta, cfg.model_dump(), {}), tmp_path / "m.pt")
    assert main(["eval-model", "--data", str(path), "--model", str(pt), "--protocol", "deform", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["n_recordings"] == 1 and res["deform_l1_cm"] > 0 and {"err1_cm", "err10_cm", "stay_deform_l1_cm"} <= set(res)
    _one_line_exit_2(capsys, ["eval-model", "--data", str(path), "--protocol", "deform", "--json"], "needs --model")


def test_recorded_models_never_fit_a_planar_cell(dataset, tmp_path):
    from coiler.predictor.export import export_torchscript, make_metadata
    from coiler.predictor.manifest import build_manifest, select, write_manifest

    cfg = PredictorConfig()
    model = build_model(dataset.meta, cfg).eval()
    folder = tmp_path / "models"
    export_torchscript(model, make_metadata(model, dataset.meta, cfg.model_dump(), {}), folder / "pignn_deform_x.pt")
    write_manifest(folder)
    entry = build_manifest(folder)["models"][0]
    assert entry["cell"] == "recorded_two_ends"
    with pytest.raises(DataError, match="no model fits"):
        select(folder, "planar_one_arm", entry["length_m"], "pignn", ("torchscript",))
    assert select(folder, "recorded_two_ends", entry["length_m"], "pignn", ("torchscript",)).name == "pignn_deform_x.pt"


# ------------------------------------------------------------------------------------ the DEFORM recordings
@pytest.mark.skipif(not (DEFORM / "dlo1_train.npz").is_file(), reason="DEFORM data not present")
def test_deform_dlo1_imports(tmp_path):
    out = tmp_path / "dlo1.h5"
    assert main(["import", "--positions", str(DEFORM / "dlo1_train.npz"), "--driven", "0,1,-2,-1", "--out", str(out)]) == 0
    ds = read_dataset(out)
    assert len(ds.trajectories) == 56 and ds.meta.N == 13 and ds.meta.n_u == 12
    assert 1.0 < sum(ds.meta.rest_lengths_m) < 1.08  # MODELS.md's median polyline 1.037 m
    rest = np.asarray(ds.meta.rest_lengths_m)
    assert rest[0] < 0.03 and rest[1] > 0.09  # the end pairs ~2 cm apart, the others ~10 cm: not uniform
    still = [t for t in ds.trajectories.values() if len(t.driven_nodes) == 2]
    assert len(still) >= 10  # "in some DLO1 recordings one end stays still"


def test_ridge_baseline_recovers_a_linear_motion(dataset):
    from coiler.predictor.baselines import Ridge
    from coiler.predictor.dataset import windows

    names = ["rec_7", "rec_10"]  # rigid translations: every marker moves with the driven ones, linear in u
    w = windows(dataset, names, 2, horizon=1)
    model = Ridge.fit(w.history, w.controls[:, 0], w.future[:, 0], 0, dataset.meta.dt_s, reg=1e-9)
    assert deform_errors(model, dataset, names, 2)["deform_l1_cm"] < 1e-3
    h = torch.as_tensor(w.history[:4], dtype=torch.float64)
    u = torch.as_tensor(w.controls[:4, 0], dtype=torch.float64)
    v, J = model.batched(h, u)
    du = torch.zeros_like(u)
    du[:, 5] = 0.01
    v2, _ = model.batched(h, u + du)
    torch.testing.assert_close((v2 - v).reshape(4, -1), (J @ du.unsqueeze(-1)).squeeze(-1), rtol=1e-6, atol=1e-9)


def test_linear_prior_is_the_ridge_model_plus_the_network(dataset):
    from coiler.predictor.baselines import Ridge
    from coiler.predictor.dataset import windows
    from coiler.predictor.train import set_normalisation

    cfg = PredictorConfig.model_validate({"model": {"linear_prior": True, "control_edges_all": True}})
    model = build_model(dataset.meta, cfg)
    w = windows(dataset, dataset.names("train"), 2, horizon=1)
    set_normalisation(model, w, dataset.meta)
    ridge = Ridge.fit(w.history, w.controls[:, 0], w.future[:, 0], 0, dataset.meta.dt_s)
    torch.nn.init.zeros_(model.decoder.net[-1].weight)
    torch.nn.init.zeros_(model.decoder.net[-1].bias)
    model.eval()
    h = torch.as_tensor(w.history[:5], dtype=torch.float32)
    u = torch.as_tensor(w.controls[:5, 0], dtype=torch.float32)
    v, J = model.batched(h, u)
    vr, _ = ridge.batched(h.double(), u.double())
    free = [2, 3, 4, 5]
    torch.testing.assert_close(v[:, free].double(), vr[:, free], rtol=1e-4, atol=1e-5)
    torch.nn.init.normal_(model.decoder.net[-1].weight, std=0.1)  # with a network: the Jacobian is still exact
    v, J = model.batched(h, u)
    du = torch.zeros_like(u)
    du[:, 4] = 0.05
    v2, _ = model.batched(h, u + du)
    torch.testing.assert_close((v2 - v).reshape(5, -1), (J @ du.unsqueeze(-1)).squeeze(-1), rtol=1e-3, atol=1e-5)
    scripted = torch.jit.script(model)
    torch.testing.assert_close(scripted.batched(h, u)[0], model.batched(h, u)[0])
