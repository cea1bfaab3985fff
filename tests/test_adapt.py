"""`coiler adapt` and `coiler.predictor.adapt`: the eager copy of a shipped model is exact, adaptation lowers the error on
the new fiber's own data, the output carries provenance and a manifest entry that `select` picks, `collect --seconds`
splits short recordings by trajectory, and the fiber name-length rule."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from coiler.cli import main
from coiler.core.config import config_root, validate
from coiler.core.errors import ConfigError
from coiler.core.schemas import FiberConfig, name_length_m, retag_length

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "coiler/models/pignn_fiber_0p6.pt"


def _cli(capsys, *argv: str) -> dict:
    code = main(list(argv))
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out.strip().splitlines()[-1])


def test_load_trainable_is_the_torchscript_model():
    from coiler.predictor.adapt import load_trainable
    from coiler.predictor.export import load_predictor

    model, metadata = load_trainable(SHIPPED)
    scripted = load_predictor(SHIPPED)
    gen = torch.Generator().manual_seed(0)
    line = torch.linspace(0.0, 0.6, 13).view(1, 1, 13, 1) * torch.tensor([1.0, 0.0])
    hist = line + 0.01 * torch.randn(5, 3, 13, 2, generator=gen)
    u = 0.05 * torch.randn(5, 3, generator=gen)
    with torch.no_grad():
        v_eager, j_eager = model.batched(hist, u)
    v_ts, j_ts = scripted.batched(hist, u)
    assert torch.allclose(v_eager, v_ts, atol=1e-6) and torch.allclose(j_eager, j_ts, atol=1e-6)
    assert metadata["fiber"]["name"] == "fiber_0p6" and metadata["physics_loss"] is True


def test_adapt_step_moves_the_weights_and_reports_the_balance():
    from coiler.predictor.adapt import adapt_step, config_from_metadata, load_trainable, meta_from_metadata, rod_params_for

    model, md = load_trainable(SHIPPED)
    cfg = config_from_metadata(md)
    rod = rod_params_for({"youngs_modulus_pa": 5e9, "density_kg_m3": 1200.0, "diameter_m": 1e-3, "friction": 0.5}, cfg,
                         meta_from_metadata(md))
    assert rod.bending_stiffness_nm2 == pytest.approx(5e9 * 3.141592653589793 * 1e-12 / 64)
    gen = torch.Generator().manual_seed(1)
    line = torch.linspace(0.0, 0.6, 13).view(1, 1, 13, 1) * torch.tensor([1.0, 0.0])
    hist = line + 0.002 * torch.randn(8, 3, 13, 2, generator=gen)
    controls = 0.05 * torch.randn(8, 3, 3, generator=gen)
    nxt = hist[:, -1] + 0.001
    before = [p.detach().clone() for p in model.parameters()]
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    fig = adapt_step(model, opt, (hist, controls, nxt), rod, cfg)
    assert fig["loss_d"] > 0 and fig["loss_p"] is not None and fig["alpha"] + fig["beta"] == pytest.approx(1.0)
    assert any(not torch.equal(a, b) for a, b in zip(before, model.parameters()))
    one = adapt_step(model, opt, (hist, controls[:, 0], nxt), rod, cfg)  # online form: one control, one next state
    assert one["loss_p"] is not None
    data = adapt_step(model, opt, (hist, controls, nxt), None, cfg, mode="data")
    assert data["loss_p"] is None and data["alpha"] is None
    with pytest.raises(ValueError):
        adapt_step(model, opt, (hist, controls, nxt), None, cfg, mode="both")


def test_collect_seconds_splits_short_recordings_by_trajectory(tmp_path, capsys):
    got = _cli(capsys, "collect", "--seconds", "10", "--out", str(tmp_path / "s10.h5"), "--json")
    assert got["trajectories"] == 3 and got["samples"] == 99 and got["train_samples"] == got["val_samples"] == 33
    got = _cli(capsys, "collect", "--seconds", "30", "--out", str(tmp_path / "s30.h5"), "--json")
    assert got["samples"] == 300 and got["trajectories"] == 6 and (got["train_samples"], got["val_samples"]) == (200, 50)


@pytest.fixture(scope="module")
def adapted(tmp_path_factory):
    """A synthetic recording of the stiff fiber and the shipped pignn adapted to it (a few steps)."""
    d = tmp_path_factory.mktemp("adapt")
    fiber = str(config_root() / "fibers/fiber_0p6_stiff.yaml")
    assert main(["collect", "--source", "synthetic", "--fiber", fiber, "--no-randomize", "--seconds", "20", "--seed", "3",
                 "--out", str(d / "rec.h5")]) == 0
    out = d / "mine" / "pignn_fiber_0p6_stiff.pt"
    code = main(["adapt", "--model", str(SHIPPED), "--fiber", fiber, "--data", str(d / "rec.h5"), "--out", str(out),
                 "--steps", "30", "--eval-every", "3", "--warmup-steps", "10", "--seed", "0", "--json"])
    return d, out, fiber, code


def test_adapt_lowers_the_error_on_its_own_fiber(adapted, capsys):
    d, out, fiber, code = adapted
    assert code == 0
    from coiler.predictor.adapt import held_out_figures, load_trainable
    from coiler.predictor.dataset import read_dataset, windows

    ds = read_dataset(d / "rec.h5")
    test = windows(ds, ds.names("test"), 2, horizon=10)
    start, _ = load_trainable(SHIPPED)
    new, md = load_trainable(out)
    before, after = held_out_figures(start, test, ds.meta.dt_s), held_out_figures(new, test, ds.meta.dt_s)
    assert after["err10_cm"] < before["err10_cm"]
    assert md["adapt"]["heldout"]["after"]["err10_cm"] == pytest.approx(after["err10_cm"], abs=1e-4)


def test_adapted_model_carries_provenance_and_is_selectable(adapted):
    d, out, fiber, code = adapted
    assert code == 0
    from coiler.predictor.export import read_metadata
    from coiler.predictor.manifest import file_sha256, read_manifest, select

    md = read_metadata(out)
    prov = md["adapt"]
    assert prov["base_model_sha256"] == file_sha256(SHIPPED) and prov["base_model"] == SHIPPED.name
    assert prov["fiber_sha256"] == file_sha256(Path(fiber)) and prov["data_sha256"] == file_sha256(d / "rec.h5")
    assert prov["seed"] == 0 and 1 <= prov["steps"] <= 30 and prov["command"].startswith("coiler adapt")
    assert md["fiber"]["name"] == "fiber_0p6_stiff" and md["fiber"]["youngs_modulus_pa"] == 5e9 and md["physics_loss"] is True
    entry = read_manifest(out.parent)[out.name]
    assert entry["sha256"] == file_sha256(out) and entry["variant"] == "pignn" and entry["cell"] == "planar_one_arm"
    assert select(out.parent, "planar_one_arm", 0.6, "pignn", ("torchscript",)) == out


def test_physics_only_step_uses_no_labels():
    """mode 'physics' (label-free, measured in bench adapt as pignn_physics_only): the step is the same whatever the
    next states say; mode 'both' is not."""
    from coiler.predictor.adapt import adapt_step, config_from_metadata, load_trainable, meta_from_metadata, rod_params_for

    def run(mode: str, nxt_offset: float) -> list[torch.Tensor]:
        model, md = load_trainable(SHIPPED)
        cfg = config_from_metadata(md)
        rod = rod_params_for(md["fiber"], cfg, meta_from_metadata(md))
        gen = torch.Generator().manual_seed(2)
        line = torch.linspace(0.0, 0.6, 13).view(1, 1, 13, 1) * torch.tensor([1.0, 0.0])
        hist = line + 0.002 * torch.randn(4, 3, 13, 2, generator=gen)
        controls = 0.05 * torch.randn(4, 3, 3, generator=gen)
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
        adapt_step(model, opt, (hist, controls, hist[:, -1] + nxt_offset), rod, cfg, mode=mode,
                   generator=torch.Generator().manual_seed(0))
        return [p.detach().clone() for p in model.parameters()]

    a, b = run("physics", 0.0), run("physics", 0.05)
    assert all(torch.equal(x, y) for x, y in zip(a, b))
    c, d = run("both", 0.0), run("both", 0.05)
    assert not all(torch.equal(x, y) for x, y in zip(c, d))


def test_first_seconds_cuts_and_resplits(tmp_path):
    from coiler.predictor.adapt import first_seconds, min_recording_message, short_recording_layout
    from coiler.predictor.dataset import read_dataset

    assert short_recording_layout(10) == (3, 33) and short_recording_layout(100) == (20, 50)
    with pytest.raises(ConfigError):
        short_recording_layout(0.5)
    assert main(["collect", "--seconds", "30", "--out", str(tmp_path / "r.h5")]) == 0
    ds = read_dataset(tmp_path / "r.h5")
    cut = first_seconds(ds, 17.0)
    assert cut.n_samples() == 170 and len(cut.trajectories) == 4  # 50 + 50 + 50 + 20 transitions, in name order
    assert sorted(n for p in ("train", "val", "test") for n in cut.names(p)) == sorted(cut.trajectories)
    assert all(cut.names(p) for p in ("train", "val", "test")) and min_recording_message(cut, 2) is None
    assert "too short to adapt from" in min_recording_message(first_seconds(ds, 3.0), 2)


def test_fiber_name_must_match_its_length(tmp_path):
    base = yaml.safe_load((config_root() / "fibers/fiber_0p6.yaml").read_text())
    assert name_length_m("fiber_0p8_x") == 0.8 and name_length_m("fiber_untrained_3d") is None
    with pytest.raises(ConfigError, match="says 0.8 m"):
        validate(FiberConfig, {**base, "name": "fiber_0p8_x", "length_m": 0.6}, "f.yaml")
    assert validate(FiberConfig, {**base, "name": "fiber_0p6_x", "length_m": 0.62}, "f.yaml").length_m == 0.62  # within 5 %
    assert retag_length("fiber_0p6", 0.8) == "fiber_0p8" and retag_length("fiber_0p6_soft", 1.25) == "fiber_1p25_soft"
    for name in ("fiber_0p6_stiff", "fiber_0p6_soft", "fiber_0p8"):  # the shipped untrained fibers pass their own rule
        fib = validate(FiberConfig, yaml.safe_load((config_root() / f"fibers/{name}.yaml").read_text()), name)
        assert abs(fib.length_m - name_length_m(fib.name)) <= 0.05 * fib.length_m


def test_data_only_adapts_a_pignn_start_without_the_physics_term(adapted):
    """`adapt_model(data_only=True)` (bench start pignn_data_only): a physics-informed start takes the data loss alone, and
    asking for both single losses at once is refused."""
    from coiler.core.config import load_named
    from coiler.core.errors import DataError
    from coiler.predictor.adapt import AdaptSettings, adapt_model
    from coiler.predictor.dataset import read_dataset

    d, _, fiber_path, _ = adapted
    fiber = load_named(FiberConfig, "fibers", fiber_path)
    ds = read_dataset(d / "rec.h5")
    settings = AdaptSettings(steps=4, eval_every=2, warmup_steps=1, seed=0)
    both, _ = adapt_model(SHIPPED, fiber, Path(fiber_path), ds, settings)
    data, _ = adapt_model(SHIPPED, fiber, Path(fiber_path), ds, settings, data_only=True)
    assert both["mode"] == "both" and data["mode"] == "data" and data["start"] == "pignn"
    with pytest.raises(DataError, match="exclude each other"):
        adapt_model(SHIPPED, fiber, Path(fiber_path), ds, settings, data_only=True, physics_only=True)
