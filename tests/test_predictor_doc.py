"""docs/predictor.md stays true: its Python example runs against every shipped model, and its metadata table lists
exactly the keys the shipped files carry."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import torch

from coiler.predictor.export import read_metadata

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "predictor.md"
ALL_MODELS = sorted((ROOT / "coiler" / "models").glob("*.pt"))
# the doc's example drives the planar cell (a 2D history, a planar twist): run it on the planar models (manifest cell
# planar_one_arm); the two-arm cell's and the recorded cables' models carry the same metadata keys
_CELLS = {e["name"]: e.get("cell") for e in json.loads((ROOT / "coiler" / "models" / "manifest.json").read_text())["models"]}
MODELS = [p for p in ALL_MODELS if _CELLS.get(p.name) == "planar_one_arm"]


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(encoding="utf-8"), flags=re.S | re.M)


def _section(title: str) -> str:
    text = DOC.read_text(encoding="utf-8")
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end]


@pytest.mark.parametrize("model", MODELS, ids=[p.name for p in MODELS])
def test_python_example_runs_on_shipped_model(model, monkeypatch, capsys):
    (code,) = _blocks("python")
    assert 'MODEL = "coiler/models/pignn_fiber_0p6.pt"' in code
    monkeypatch.chdir(ROOT)
    threads = torch.get_num_threads()
    try:
        exec(compile(code.replace("coiler/models/pignn_fiber_0p6.pt", str(model.relative_to(ROOT))), str(DOC), "exec"), {})
    finally:
        torch.set_num_threads(threads)
    out = capsys.readouterr().out
    assert "vx_m_s" in out


def test_metadata_table_lists_every_key_of_the_shipped_files():
    rows = [line for line in _section("Metadata").splitlines() if line.startswith("| `")]
    documented = {key for row in rows for key in re.findall(r"`([a-z_A-Z0-9]+)`", row.split("|")[1])}
    seen = set()
    for model in ALL_MODELS:
        keys = set(read_metadata(model))
        assert keys <= documented, (model.name, keys - documented)
        seen |= keys
    assert seen == documented  # nothing documented that no shipped file has


def test_control_layout_table_matches_shipped_planar_models():
    meta = read_metadata(ROOT / "coiler" / "models" / "pignn_fiber_0p6.pt")
    row = next(line for line in _section("Control layout per cell").splitlines() if line.startswith("| planar"))
    (group,) = meta["control_layout"]
    assert json.dumps({"node": group["node"], "inputs": group["inputs"], "kind": group["kind"]}) in row
    assert json.dumps(meta["fixed_nodes"]) in row
    assert all(name in row for name in meta["control_names"])
    assert f"| {meta['d']} | {meta['n_u']} |" in row


def test_refusals_and_dtypes_are_as_documented():
    """The 'What a model refuses' and dtype paragraphs, checked on the bare TorchScript module."""
    from coiler.predictor.export import quiet_jit

    with quiet_jit():
        module = torch.jit.load(str(ROOT / "coiler" / "models" / "pignn_fiber_0p6.pt")).eval()
    meta = json.loads(module.metadata_json)
    m1, N, d, n_u = meta["m"] + 1, meta["N"], meta["d"], meta["n_u"]
    h = 0.3 * torch.rand(m1, N, d, generator=torch.Generator().manual_seed(0))
    u = torch.tensor([0.02, -0.01, 0.1])
    with torch.no_grad():
        for bad_h, bad_u, fragment in ((torch.zeros(m1 + 1, N, d), u, "history must have shape"),
                                       (h.transpose(1, 2), u, "history must have shape"),
                                       (h, torch.zeros(n_u + 1), "control must have shape"),
                                       (h, u.view(1, n_u), "control must have shape")):
            for method in (module.forward, module.predict_with_jacobian, module.step):
                with pytest.raises(torch.jit.Error, match=fragment):
                    method(bad_h, bad_u)
        v32, J32 = module.predict_with_jacobian(h, u)
        v64, J64 = module.predict_with_jacobian(h.double(), u.double())
        assert v64.dtype == torch.float32 and torch.equal(v64, v32) and torch.equal(J64, J32)
        h_nan = h.clone()
        h_nan[-1, 5, 0] = float("nan")
        v_nan, J_nan = module.predict_with_jacobian(h_nan, u)
        assert torch.isnan(v_nan).all() and torch.isnan(J_nan).all()  # not refused: NaN everywhere, fixed rows included
        assert torch.all(v32[meta["fixed_nodes"]] == 0) and torch.all(J32.view(N, d, n_u)[meta["fixed_nodes"]] == 0)
