"""Adapting the physics-structured predictor to a new fiber (`coiler adapt` with a structured start): the rod moves to
the recording (rest lengths from the data, θ re-identified) and then predicts a known rod's motion it was not fitted
to far better than before; and a
structured model trained on a 0.6 m fiber, adapted to an 0.8 m one, fits it better, keeps its variant and carries
what the refit changed."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from coiler.cli import main
from coiler.core.config import config_root
from coiler.core.errors import DataError
from coiler.predictor.config import PredictorConfig
from coiler.predictor.dataset import DatasetMeta, Windows
from coiler.predictor.rod_step import rollout_rod

META = DatasetMeta(N=7, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,),
                   control_layout=({"node": 6, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                   control_names=("vx_m_s", "vy_m_s", "wz_rad_s"), fiber={"name": "f", "length_m": 0.6, "friction": 0.3})
CFG = PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1, "structure": {"enabled": True}}})


def _rod_windows(rod, rest_m: float, S=8, T=30, H=3, seed=0) -> Windows:
    """Windows of the rod's own motion under small random twists, from a slack arc (spacing ``rest_m``, 1 rad)."""
    g = torch.Generator().manual_seed(seed)
    phi = torch.linspace(-0.5, 0.5, rod.N, dtype=torch.float64)
    radius = rest_m * (rod.N - 1)  # arc length = radius x 1 rad
    x0 = torch.stack([radius * torch.sin(phi), radius * (1.0 - torch.cos(phi))], dim=-1)
    hist = x0.expand(S, 3, rod.N, rod.d).clone()
    ctrl = (torch.rand(S, T, rod.n_u, generator=g, dtype=torch.float64) - 0.5) * 0.1
    with torch.no_grad():
        full = torch.cat([hist, rollout_rod(rod, hist, ctrl)], dim=1)
    hs = torch.cat([full[:, t - 2:t + 1] for t in range(2, T - H + 2)])
    us = torch.cat([ctrl[:, t - 2:t - 2 + H] for t in range(2, T - H + 2)])
    fs = torch.cat([full[:, t + 1:t + 1 + H] for t in range(2, T - H + 2)])
    return Windows(history=hs.numpy(), controls=us.numpy(), future=fs.numpy(), future_true=fs.numpy(),
                   future_confidence=np.ones(fs.shape[:3]))


def _rollout_rmse_cm(rod, win: Windows) -> float:
    with torch.no_grad():
        pred = rollout_rod(rod, torch.as_tensor(win.history), torch.as_tensor(win.controls))
    return 100.0 * float(torch.sqrt(((pred - torch.as_tensor(win.future)) ** 2).sum(-1).mean()))


def test_refit_takes_the_recordings_rest_lengths_and_fits_its_motion():
    from coiler.predictor.structured_fit import make_rod, refit_to_recording
    from coiler.predictor.train import build_model

    truth = make_rod(META, CFG, [0.1] * 6, {"bending_m4_s2": 0.02, "stretch_m2_s2": 1e5, "damping_1_s": 2.0, "friction": 0.4})
    win, test = _rod_windows(truth, 0.1, seed=0), _rod_windows(truth, 0.1, seed=1)  # a 0.6 m rod's motion
    start = build_model(META, CFG, [0.07] * 6).eval()  # trained on a 0.42 m one, θ elsewhere
    with torch.no_grad():
        start.rod.log_theta.copy_(torch.log(torch.tensor([0.06, 1e4, 0.5, 0.8], dtype=torch.float64)))
        start.gnn.decoder.net[-1].weight.normal_(0.0, 0.1)  # a residual the refit must leave alone
    gnn_before = {k: v.clone() for k, v in start.gnn.state_dict().items()}
    new, record = refit_to_recording(start, META, win, CFG, seed=0)
    assert np.allclose(new.rod.rest.numpy(), 0.1, rtol=2e-3) and record["length_m_after"] == pytest.approx(0.6, rel=2e-3)
    assert record["length_m_before"] == pytest.approx(0.42)
    assert record["theta_fitted"] != record["theta_initial"] == start.rod.theta_dict()
    assert record["fit_rmse_cm_last"] < 0.3 * record["fit_rmse_cm_first"]
    # on motion it was not fitted to, the moved rod predicts the new rod far better than the start's rod
    # (measured: 5.0 → 0.05 cm; the rest lengths alone, with the start's θ, give 0.19 cm)
    assert _rollout_rmse_cm(new.rod, test) < 0.2 * _rollout_rmse_cm(start.rod, test)
    assert _rollout_rmse_cm(new.rod, test) < 0.5 * _rollout_rmse_cm(make_rod(META, CFG, [0.1] * 6, start.rod.theta_dict()), test)
    assert all(torch.equal(v, new.gnn.state_dict()[k]) for k, v in gnn_before.items())
    assert start.rod.rest.tolist() == pytest.approx([0.07] * 6)  # the start itself is untouched


@pytest.fixture(scope="module")
def structured_0p8(tmp_path_factory):
    """A small structured model trained on synthetic 0.6 m data, adapted with `coiler adapt` to a 0.8 m recording."""
    from coiler.core.schemas import FiberConfig
    from coiler.predictor.dataset import read_dataset, write_dataset
    from coiler.predictor.export import export_torchscript, make_metadata
    from coiler.predictor.synthetic import make_dataset
    from coiler.predictor.train import load_checkpoint, train

    d = tmp_path_factory.mktemp("adapt_structured")
    fiber = FiberConfig.model_validate(json.loads(json.dumps(
        __import__("yaml").safe_load((config_root() / "fibers/fiber_0p6.yaml").read_text()))))
    ds = read_dataset(write_dataset(d / "train.h5", *make_dataset(fiber, 8, 40, seed=0)))
    cfg = PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1, "structure": {"enabled": True, "fit_iterations": 20}},
                                          "training": {"epochs": 1, "physics": {"enabled": False}, "val_horizon": 3}})
    res = train(ds, cfg, d, progress=False, name="s")
    model, meta, c, info = load_checkpoint(res.checkpoint)
    start = export_torchscript(model, make_metadata(model, meta, c.model_dump(), info), d / "structured_fiber_0p6.pt")
    fiber_0p8 = str(config_root() / "fibers/fiber_0p8.yaml")
    assert main(["collect", "--source", "synthetic", "--fiber", fiber_0p8, "--no-randomize", "--seconds", "20", "--seed", "3",
                 "--out", str(d / "rec.h5")]) == 0
    return d, start, fiber_0p8


def test_a_structured_model_adapts_to_another_length(structured_0p8, capsys):
    from coiler.predictor.adapt import load_trainable
    from coiler.predictor.export import read_metadata
    from coiler.predictor.manifest import read_manifest

    d, start, fiber = structured_0p8
    out = d / "mine" / "structured_fiber_0p8.pt"
    code = main(["adapt", "--model", str(start), "--fiber", fiber, "--data", str(d / "rec.h5"), "--out", str(out),
                 "--other-length", "--steps", "20", "--eval-every", "5", "--seed", "0", "--json"])
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and got["start"] == "structured" and got["mode"] == "data"
    assert got["refit"]["length_m_before"] == pytest.approx(0.6, rel=0.05)
    assert got["refit"]["length_m_after"] == pytest.approx(0.8, rel=0.05)
    assert got["kept"] in ("refit", "refit+adapted")
    assert got["err10_cm_after"] < got["err10_cm_before"]
    new, md = load_trainable(out)
    assert float(new.rod.rest.sum()) == pytest.approx(got["refit"]["length_m_after"], rel=1e-4)
    assert md["variant"] == "structured" and md["rod_theta"] == pytest.approx(new.rod.theta_dict())
    assert read_metadata(out)["adapt"]["refit"]["theta_fitted"] == pytest.approx(md["rod_theta"], rel=1e-6)
    assert read_manifest(out.parent)[out.name]["variant"] == "structured"


def test_load_trainable_of_a_structured_file_is_the_torchscript_model(structured_0p8):
    from coiler.predictor.adapt import load_trainable
    from coiler.predictor.export import load_predictor

    _, start, _ = structured_0p8
    model, _ = load_trainable(start)
    scripted = load_predictor(start)
    x = np.zeros((13, 2))
    x[:, 0] = np.linspace(0.0, 0.6, 13)
    hist = np.stack([x, x + 0.001, x + 0.002])
    u = np.array([0.02, -0.01, 0.1])
    with torch.no_grad():
        v, J = model.predict_with_jacobian(torch.tensor(hist, dtype=torch.float32), torch.tensor(u, dtype=torch.float32))
    v_ts, J_ts = scripted.jacobian(hist, u)
    assert np.allclose(v.numpy(), v_ts, atol=1e-6) and np.allclose(J.numpy(), J_ts, atol=1e-6)


def test_the_shipped_structured_file_rebuilds_exactly_gravity_included():
    """DEFORM DLO1's structured model hangs under gravity: the file records it, so the eager rebuild is the file."""
    from coiler.predictor.adapt import load_trainable
    from coiler.predictor.export import MODELS_DIR

    path = MODELS_DIR / "structured_deform_dlo1.pt"
    model, md = load_trainable(path)
    assert md["gravity_m_s2"][2] == pytest.approx(-9.80665) and len(md["rest_lengths_m"]) == 12
    scripted = torch.jit.load(str(path))
    gen = torch.Generator().manual_seed(0)
    hist = torch.linspace(0.0, 1.0, 13).view(1, 1, 13, 1) * torch.tensor([1.0, 0.0, 0.0]) + 0.01 * torch.randn(3, 3, 13, 3, generator=gen)
    u = 0.05 * torch.randn(3, 12, generator=gen)
    with torch.no_grad():
        v, J = model.batched(hist, u)
    v_ts, J_ts = scripted.batched(hist, u)
    assert torch.allclose(v, v_ts, atol=1e-6) and torch.allclose(J, J_ts, atol=1e-6)


def test_a_structured_start_refuses_the_label_free_loss(structured_0p8):
    from coiler.core.config import load_named
    from coiler.core.schemas import FiberConfig
    from coiler.predictor.adapt import AdaptSettings, adapt_model
    from coiler.predictor.dataset import read_dataset

    d, start, fiber = structured_0p8
    with pytest.raises(DataError, match="structured model's physics is its rod step"):
        adapt_model(start, load_named(FiberConfig, "fibers", fiber), fiber, read_dataset(d / "rec.h5"), AdaptSettings(steps=1),
                    physics_only=True, other_length=True)
