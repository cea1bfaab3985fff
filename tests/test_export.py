"""Model files: eager == TorchScript (1e-6), metadata inside the file, loadable in a fresh process importing only
torch, the torch.export artefact agrees, the loader satisfies `Predictor`; bad files are one-line `DataError`s."""

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

from coiler.core.errors import DataError
from coiler.core.interfaces import Predictor
from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, DatasetMeta
from coiler.predictor.export import export_pt2, export_torchscript, load_predictor, make_metadata, read_metadata
from coiler.predictor.model import PIGNN

META = DatasetMeta(N=13, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), control_layout=({"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"},),
                   control_names=tuple(PLANAR_CONTROL_NAMES), fiber={"name": "fiber_0p6", "length_m": 0.6}, source="synthetic")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    torch.manual_seed(0)
    model = PIGNN(13, 2, 3, 2, 0.1, [0], [12], hidden=16, message_steps=2).eval()
    model.set_normalisation(0.02, 0.05, torch.tensor([0.03, 0.03, 0.2]), 0.02)
    md = make_metadata(model, META, {"model": {"hidden": 16}}, {"command": "coiler train --data x.h5", "dataset_sha256": "ab" * 32})
    folder = tmp_path_factory.mktemp("models")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # our export must not leak torch.jit's notices
        pt = export_torchscript(model, md, folder / "m.pt")
    pt2 = export_pt2(model, md, folder / "m.pt2")
    return model, pt, pt2


def _inputs(seed=0):
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 0.6, 13)
    base = np.stack([s, 0.1 * np.sin(3 * s)], 1)
    h = np.stack([base + 0.002 * k * rng.normal(size=base.shape) for k in range(3)])
    return h, np.array([0.04, -0.01, 0.2])


def test_eager_and_scripted_agree(files):
    model, pt, _ = files
    p = load_predictor(pt, expect_N=13, expect_d=2, expect_dt_s=0.1)
    for seed in range(3):
        h, u = _inputs(seed)
        with torch.no_grad():
            v, J = model.predict_with_jacobian(torch.tensor(h, dtype=torch.float32), torch.tensor(u, dtype=torch.float32))
        v2, J2 = p.jacobian(h, u)
        np.testing.assert_allclose(v2, v.numpy(), atol=1e-6)
        np.testing.assert_allclose(J2, J.numpy(), atol=1e-6)
        np.testing.assert_allclose(p.predict(h, u), v.numpy(), atol=1e-6)
    assert isinstance(p, Predictor)


def test_metadata_in_file(files):
    md = read_metadata(files[1])
    assert (md["N"], md["d"], md["m"], md["n_u"], md["dt_s"]) == (13, 2, 2, 3, 0.1)
    assert md["training_command"].startswith("coiler train") and md["dataset_sha256"] == "ab" * 32
    assert md["control_names"] == ["vx_m_s", "vy_m_s", "wz_rad_s"] and md["units"]["output"] == "m/s"


def test_fresh_process_with_only_torch(files):
    model, pt, _ = files
    h, u = _inputs(1)
    code = (
        "import json, sys, torch\n"
        f"m = torch.jit.load({str(pt)!r})\n"
        "meta = json.loads(m.metadata_json)\n"
        f"h = torch.tensor({h.tolist()!r}, dtype=torch.float32); u = torch.tensor({u.tolist()!r}, dtype=torch.float32)\n"
        "v, J = m.predict_with_jacobian(h, u)\n"
        "print(json.dumps({'N': meta['N'], 'v': m(h, u).tolist(), 'J': J.tolist(), 'mods': sorted(k for k in sys.modules if k.startswith('coiler'))}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["N"] == 13 and res["mods"] == []
    with torch.no_grad():
        v, J = model.predict_with_jacobian(torch.tensor(h, dtype=torch.float32), torch.tensor(u, dtype=torch.float32))
    np.testing.assert_allclose(np.array(res["v"]), v.numpy(), atol=1e-6)
    np.testing.assert_allclose(np.array(res["J"]), J.numpy(), atol=1e-6)


def test_torch_export_artefact_agrees(files):
    model, _, pt2 = files
    h, u = _inputs(2)
    ht, ut = torch.tensor(h, dtype=torch.float32), torch.tensor(u, dtype=torch.float32)
    v2, J2 = torch.export.load(str(pt2)).module()(ht, ut)
    with torch.no_grad():
        v, J = model.predict_with_jacobian(ht, ut)
    torch.testing.assert_close(v2.detach(), v, atol=1e-6, rtol=0)
    torch.testing.assert_close(J2.detach(), J, atol=1e-6, rtol=0)


@pytest.mark.parametrize("kw, fragment", [
    ({"expect_N": 12}, "built for N = 13 keypoints, expected 12"),
    ({"expect_d": 3}, "built for d = 2 dimensions, expected 3"),
    ({"expect_dt_s": 0.05}, "built for dt_s = 0.1 s, expected 0.05 s"),
    ({"expect_n_u": 6}, "built for n_u = 3 control inputs, expected 6"),
])
def test_model_for_other_layout_is_refused(files, kw, fragment):
    with pytest.raises(DataError) as info:
        load_predictor(files[1], **kw)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_corrupt_and_foreign_files(tmp_path):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(DataError, match="not a TorchScript model file"):
        load_predictor(bad)
    foreign = tmp_path / "foreign.pt"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(foreign))
    with pytest.raises(DataError, match="foreign TorchScript file"):
        load_predictor(foreign)
    with pytest.raises(DataError, match="not found"):
        load_predictor(tmp_path / "missing.pt")
