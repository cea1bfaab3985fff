"""Shipped models are checked against coiler/models/manifest.json (sha256) before they are loaded."""

from __future__ import annotations

import json
import shutil

import pytest

from coiler.cli import main
from coiler.core.errors import DataError
from coiler.predictor import export
from coiler.predictor.fkm import load_fkm
from coiler.predictor.manifest import MANIFEST_NAME, build_manifest, file_sha256
from coiler.predictor.manifest import main as manifest_main

FIELDS = {"name", "kind", "fiber", "length_m", "variant", "N", "d", "n_u", "dt_s", "sha256"}


def test_shipped_manifest_is_up_to_date_and_complete():
    assert manifest_main(["--check"]) == 0, "run: python -m coiler.predictor.manifest"
    doc = json.loads((export.MODELS_DIR / MANIFEST_NAME).read_text())
    names = {e["name"] for e in doc["models"]}
    on_disk = {p.name for p in export.MODELS_DIR.iterdir() if p.suffix in (".pt", ".pt2", ".npz")}
    assert names == on_disk
    for e in doc["models"]:
        assert FIELDS <= set(e), e["name"]
        assert e["sha256"] == file_sha256(export.MODELS_DIR / e["name"])
        assert e["kind"] == {".pt": "torchscript", ".pt2": "pt2", ".npz": "fkm"}[e["name"][e["name"].rindex("."):]]
        assert e["name"].startswith(e["variant"] + "_" + e["fiber"])
        if e["cell"] == "recorded_two_ends":  # DEFORM DLO models (MODELS.md): 13 markers in 3D, 4 driven, 10 Hz
            assert (e["N"], e["d"], e["n_u"], e["dt_s"]) == (13, 3, 12, 0.1) and e["fiber"].startswith("deform_dlo")
            continue
        layout = {"planar_one_arm": (13, 2, 3, 0.1), "dual_two_arm": (13, 3, 12, 0.1)}[e["cell"]]
        assert (e["N"], e["d"], e["n_u"], e["dt_s"]) == layout
        assert (e["cell"] == "dual_two_arm") == e["name"].endswith(("_dual.pt", "_dual.npz"))
        assert e["length_m"] == {"fiber_0p6": 0.6, "fiber_1p0": 1.0}[e["fiber"]]


@pytest.fixture
def models_copy(tmp_path, monkeypatch):
    """A copy of the shipped models folder (with its manifest), made the default models folder."""
    folder = tmp_path / "models"
    shutil.copytree(export.MODELS_DIR, folder, ignore=shutil.ignore_patterns("*.md"))
    monkeypatch.setattr(export, "MODELS_DIR", folder)
    return folder


def _flip_byte(path, offset_from_end=100):
    data = bytearray(path.read_bytes())
    data[-offset_from_end] ^= 0x01
    path.write_bytes(bytes(data))


def test_intact_copy_loads(models_copy):
    p = export.load_predictor(export.default_model_path("fiber_0p6", "pignn"))
    assert p.N == 13
    J, _ = load_fkm(models_copy / "fkm_fiber_0p6.npz", 26, 3)
    assert J.shape == (26, 3)


def test_flipped_byte_in_default_model_is_refused(models_copy, capsys):
    _flip_byte(models_copy / "pignn_fiber_0p6.pt")
    assert main(["bench", "predictor", "--iterations", "1", "--warmup", "0"]) == 2  # the default-model path
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pignn_fiber_0p6.pt: sha256" in err[0] and "does not match" in err[0], err


def test_flipped_byte_in_fkm_model_is_refused(models_copy):
    _flip_byte(models_copy / "fkm_fiber_0p6.npz", 10)
    with pytest.raises(DataError, match="does not match"):
        load_fkm(models_copy / "fkm_fiber_0p6.npz", 26, 3)


def test_unlisted_file_in_models_folder_is_refused(models_copy):
    shutil.copy(models_copy / "pignn_fiber_0p6.pt", models_copy / "pignn_fiber_x.pt")
    with pytest.raises(DataError, match="not listed"):
        export.load_predictor(models_copy / "pignn_fiber_x.pt")


def test_rewriting_the_manifest_accepts_a_changed_model(models_copy):
    _flip_byte(models_copy / "no_physics_fiber_0p6.pt", 5000)
    assert manifest_main(["--folder", str(models_copy), "--check"]) == 1
    with pytest.raises(DataError):
        export.read_metadata(models_copy / "no_physics_fiber_0p6.pt")
    assert manifest_main(["--folder", str(models_copy)]) == 0
    assert build_manifest(models_copy) == json.loads((models_copy / MANIFEST_NAME).read_text())
    # verified now; the flipped byte itself may or may not break the archive, but the check is not the sha256
    try:
        export.read_metadata(models_copy / "no_physics_fiber_0p6.pt")
    except DataError as err:
        assert "sha256" not in str(err)


def test_user_model_outside_a_manifest_folder_is_trusted(tmp_path):
    shutil.copy(export.MODELS_DIR / "pignn_fiber_0p6.pt", tmp_path / "mine.pt")
    assert export.load_predictor(tmp_path / "mine.pt").N == 13
