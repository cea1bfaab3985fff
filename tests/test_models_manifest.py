"""Models chosen by what they fit: the manifest (cell, length, variant, material), `coiler models list`, `--models DIR`,
and the variant / cell checks at load."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from coiler import controller_registry as reg
from coiler.cli import main
from coiler.core.errors import DataError
from coiler.predictor import export
from coiler.predictor.manifest import MANIFEST_NAME, cell_name, file_sha256, select, write_manifest
from coiler.tasks import load_task
from coiler.trial import load_mpc_config

ROOT = Path(__file__).resolve().parents[1]
NEW_FIELDS = {"cell", "fiber_family", "material", "dataset_sha256"}


def _zip_metadata(path: Path) -> dict:
    from coiler.predictor.manifest import _metadata

    return _metadata(path, {".pt": "torchscript", ".pt2": "pt2", ".npz": "fkm"}[path.suffix])


def test_shipped_manifest_v2_entries_come_from_each_files_metadata():
    doc = json.loads((export.MODELS_DIR / MANIFEST_NAME).read_text())
    assert doc["format_version"] == 2
    for e in doc["models"]:
        meta = _zip_metadata(export.MODELS_DIR / e["name"])
        assert NEW_FIELDS <= set(e), e["name"]
        if e["cell"] == "recorded_two_ends":  # the real-recording models (coiler import): another cell, never planar
            assert (e["d"], e["n_u"]) == (3, 12) and e["length_m"] == meta["fiber"]["length_m"]
            assert e["variant"] == (meta.get("variant") or ("pignn" if meta["physics_loss"] else "no_physics"))
            continue
        assert e["cell"] == ("dual_two_arm" if Path(e["name"]).stem.endswith("_dual") else "planar_one_arm")
        assert e["cell"] == cell_name(meta["d"], meta["n_u"], meta.get("control_layout"), meta["N"])
        assert e["fiber_family"] == "fiber"
        assert e["length_m"] == meta["fiber"]["length_m"]
        assert e["material"] == {"youngs_modulus_pa": meta["fiber"]["youngs_modulus_pa"],
                                 "density_kg_m3": meta["fiber"]["density_kg_m3"], "diameter_m": meta["fiber"]["diameter_m"]}
        assert e["dataset_sha256"] == meta.get("dataset_sha256", meta.get("data_sha256"))
        assert len(e["dataset_sha256"]) == 64
        if e["kind"] != "fkm":  # the variant is what the weights were trained with, not only what the file is called
            assert e["variant"] == ("pignn" if meta["physics_loss"] else "no_physics")


def test_cell_names():
    planar = [{"node": 12, "inputs": [0, 1, 2], "kind": "planar_twist"}]
    assert cell_name(2, 3, planar, 13) == "planar_one_arm"
    assert cell_name(2, 3) == "planar_one_arm"
    assert cell_name(3, 6) == "spatial_one_arm"
    assert cell_name(2, 3, [{"node": 5, "inputs": [0, 1, 2]}], 13) != "planar_one_arm"  # drives a middle keypoint
    assert cell_name(2, 6, [{"node": 0, "inputs": [0, 1, 2]}, {"node": 12, "inputs": [3, 4, 5]}], 13) == "d2_u6_2arm"
    assert cell_name(None, 3) is None


def test_models_list_table_and_json(capsys):
    assert main(["models", "list"]) == 0
    out = capsys.readouterr().out
    assert "pignn_fiber_0p6.pt" in out and "planar_one_arm" in out and "no_physics" in out
    assert main(["models", "list", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    on_disk = sorted(p.name for p in export.MODELS_DIR.iterdir() if p.suffix in (".pt", ".pt2", ".npz"))
    assert sorted(m["name"] for m in doc["models"]) == on_disk
    assert doc["n_models"] == len(on_disk)


def test_models_list_of_a_folder_without_manifest_is_one_line(tmp_path, capsys):
    assert main(["models", "list", "--models", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "manifest.json" in err[0]


def _new_fiber_task(tmp_path: Path, length_m: float = 0.6, friction: float = 0.45, name: str = "my_fiber") -> Path:
    """A fiber file under a new name (not a shipped one) and a copy of case1 using it."""
    fiber = yaml.safe_load((ROOT / "configs/fibers/fiber_0p6.yaml").read_text())
    fiber.update(name=name, length_m=length_m, friction=friction)
    fiber_path = tmp_path / f"{name}.yaml"
    fiber_path.write_text(yaml.safe_dump(fiber))
    task = yaml.safe_load((ROOT / "configs/tasks/case1.yaml").read_text())
    task.update(name=f"case1_{name}", fiber=str(fiber_path))
    if length_m != 0.6:  # keep the target a shape this fiber can take: scale it with the length
        task["target_m"] = [[c * length_m / 0.6 for c in row] for row in task["target_m"]]
    task_path = tmp_path / f"case1_{name}.yaml"
    task_path.write_text(yaml.safe_dump(task))
    return task_path


def test_a_new_fiber_name_of_a_shipped_length_gets_the_shipped_models(tmp_path):
    task = load_task(str(_new_fiber_task(tmp_path)))
    assert task.fiber.name == "my_fiber"
    for ctrl, name in (("pignn", "pignn_fiber_0p6.pt"), ("no_physics", "no_physics_fiber_0p6.pt"),
                       ("gnn_online_residual", "no_physics_fiber_0p6.pt"), ("fkm", "fkm_fiber_0p6.npz")):
        assert reg.model_file(ctrl, task) == export.MODELS_DIR / name
    assert reg.model_file("online_learning", task) is None
    near = load_task(str(_new_fiber_task(tmp_path, length_m=0.97, name="near_1m")))  # within 5 % of 1.0 m
    assert reg.model_file("pignn", near).name == "pignn_fiber_1p0.pt"


def test_nothing_fits_is_one_line_naming_what_was_wanted_and_offered(tmp_path):
    task = load_task(str(_new_fiber_task(tmp_path, length_m=0.8, name="fiber_0p8")))
    with pytest.raises(DataError) as err:
        reg.model_file("pignn", task)
    msg = str(err.value)
    assert "\n" not in msg
    assert "planar_one_arm" in msg and "0.80 m" in msg and "pignn" in msg
    assert "pignn planar_one_arm 0.60 m (pignn_fiber_0p6.pt)" in msg and "1.00 m" in msg


def test_coiler_run_on_a_new_fiber_file_uses_the_shipped_model_and_names_the_fiber_file(tmp_path, capsys):
    task_path = _new_fiber_task(tmp_path)
    code = main(["run", "--task", str(task_path), "--duration", "0.3", "--runs", str(tmp_path / "runs"), "--json"])
    assert code in (0, 1)  # a (short) trial ran: neither bad input nor a crash
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    summary = json.loads((Path(out["run_dir"]) / "summary.json").read_text())
    assert Path(summary["model"]) == export.MODELS_DIR / "pignn_fiber_0p6.pt"
    assert summary["fiber"] == "my_fiber"
    fiber_file = tmp_path / "my_fiber.yaml"
    assert Path(summary["fiber_file"]) == fiber_file
    assert summary["fiber_file_sha256"] == file_sha256(fiber_file)
    drawn = summary["drawn"]
    assert drawn["randomized"] is True and drawn["friction_nominal"] == 0.45
    assert 0.45 * 4 / 7 - 1e-12 <= drawn["friction"] <= 0.45 * 10 / 7 + 1e-12  # centred on the file's own friction
    assert drawn["friction"] == pytest.approx(0.45 * drawn["friction_scale"], rel=1e-15)
    assert drawn["friction"] == summary["fiber_params"]["friction"]
    assert len(drawn["marker_offsets_m"]) == 13 and drawn["marker_offsets_m"][0] == 0.0
    assert abs(drawn["marker_offsets_m"][-1]) < 1e-12 and max(map(abs, drawn["marker_offsets_m"])) <= 0.002 + 1e-12
    assert abs(drawn["initial_curvature_offset_1_m"]) <= 0.25
    assert drawn["initial_curvature_1_m"] == summary["initial_curvature_1_m"]


@pytest.fixture
def own_models(tmp_path):
    """A folder of one's own models: only the 0.6 m no_physics file and its manifest."""
    folder = tmp_path / "mine"
    folder.mkdir()
    shutil.copy(export.MODELS_DIR / "no_physics_fiber_0p6.pt", folder / "np06.pt")
    write_manifest(folder)
    return folder


def test_models_dir_offers_its_own_models(own_models):
    task = load_task("case1")
    assert reg.model_file("no_physics", task, models_dir=own_models) == own_models / "np06.pt"
    with pytest.raises(DataError, match=r"wanted a pignn model for cell planar_one_arm.*offers: no_physics planar_one_arm 0.60 m \(np06.pt\)"):
        reg.model_file("pignn", task, models_dir=own_models)


def test_models_dir_with_a_format_1_manifest_is_read(own_models):
    doc = json.loads((own_models / MANIFEST_NAME).read_text())
    doc["format_version"] = 1
    for e in doc["models"]:
        for k in ("cell", "fiber_family", "material", "dataset_sha256"):
            e.pop(k)
    (own_models / MANIFEST_NAME).write_text(json.dumps(doc))
    assert select(own_models, "planar_one_arm", 0.6, "no_physics", ("torchscript",)).name == "np06.pt"


def test_run_with_models_dir_that_fits_nothing_is_one_line_exit_2(own_models, capsys):
    assert main(["run", "--task", "case1", "--models", str(own_models), "--duration", "0.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no model fits task 'case1'" in err[0] and "pignn" in err[0]


def test_trials_key_uses_the_model_chosen_from_models_dir(own_models, capsys):
    from coiler.batch import plan_batch

    (key, _), = plan_batch(["case1"], ["no_physics"], [0], models_dir=own_models)
    assert key.model_sha256 == file_sha256(own_models / "np06.pt")
    (shipped, _), = plan_batch(["case1"], ["no_physics"], [0])
    assert shipped.model_sha256 == file_sha256(export.MODELS_DIR / "no_physics_fiber_0p6.pt")
    # coiler trials takes --models, and a grid no model of it fits is refused before any trial
    assert main(["trials", "--tasks", "case1", "--controllers", "pignn", "--seeds", "1", "--models", str(own_models),
                 "--out", str(own_models.parent / "batch"), "--no-progress"]) == 2
    assert "no model fits" in capsys.readouterr().err


def _ctx(task, **kw):
    from coiler.core.types import n_controls

    return reg.ControllerContext(task, n_controls(task.config.dimension), load_mpc_config(realtime=False), **kw)


@pytest.mark.parametrize("controller, weights", [("no_physics", "pignn_fiber_0p6.pt"), ("pignn", "no_physics_fiber_0p6.pt"),
                                                 ("gnn_online_residual", "pignn_fiber_0p6.pt")])
def test_a_controller_refuses_weights_of_the_other_variant(controller, weights):
    with pytest.raises(DataError, match=r"physics_loss: (true|false)\) cannot run as controller") as err:
        reg.build(controller, _ctx(load_task("case1"), model_path=export.MODELS_DIR / weights))
    assert "\n" not in str(err.value)


def test_wrong_variant_on_the_command_line_is_one_line_exit_2(capsys):
    assert main(["run", "--task", "case1", "--controller", "no_physics", "--model",
                 str(export.MODELS_DIR / "pignn_fiber_0p6.pt"), "--duration", "0.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a pignn model" in err[0] and "'no_physics'" in err[0]


def test_a_model_for_another_cell_is_refused():
    task = load_task("case1")
    with pytest.raises(DataError, match="cell d2_u3_1arm|cell spatial_one_arm"):
        reg.check_model_cell(Path("m.pt"), {"d": 3, "n_u": 6, "N": 13}, task)
    with pytest.raises(DataError, match="runs in cell planar_one_arm"):
        reg.check_model_cell(Path("m.pt"), {"d": 2, "n_u": 3, "N": 13, "control_layout": [{"node": 6, "inputs": [0, 1, 2]}]}, task)
    reg.check_model_cell(Path("m.pt"), {"d": 2, "n_u": 3, "N": 13, "control_layout": [{"node": 12, "inputs": [0, 1, 2]}]}, task)


def test_a_model_of_another_length_given_with_model_is_refused(capsys):
    assert main(["run", "--task", "case4", "--controller", "fkm", "--model", str(export.MODELS_DIR / "fkm_fiber_0p6.npz"),
                 "--duration", "0.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "0.60 m fiber" in err[0]


def test_export_into_a_models_folder_enters_the_file_into_its_manifest(tmp_path, capsys):
    """`coiler export` into a folder with a manifest (as coiler/models): the new file's entry is written there, so the
    read-back (and any later load) does not refuse it; the folder's other entries stay as they were."""
    from coiler.core.schemas import FiberConfig
    from coiler.predictor.config import PredictorConfig
    from coiler.predictor.dataset import read_dataset, write_dataset
    from coiler.predictor.synthetic import make_dataset
    from coiler.predictor.train import train

    fiber = FiberConfig.model_validate({"name": "fiber_0p48", "length_m": 0.48, "n_markers": 7})
    ds = read_dataset(write_dataset(tmp_path / "d.h5", *make_dataset(fiber, 4, 20, seed=0)))
    cfg = PredictorConfig.model_validate({"model": {"hidden": 16, "message_steps": 1},
                                          "training": {"epochs": 1, "physics": {"enabled": False}, "val_horizon": 3}})
    ckpt = train(ds, cfg, tmp_path / "runs", progress=False, name="no_physics").checkpoint
    folder = tmp_path / "models"
    folder.mkdir()
    shutil.copy(export.MODELS_DIR / "fkm_fiber_0p6.npz", folder)
    write_manifest(folder)
    before = json.loads((folder / MANIFEST_NAME).read_text())["models"]
    out = folder / "no_physics_fiber_0p48.pt"
    assert main(["export", "--checkpoint", str(ckpt), "--out", str(out), "--no-pt2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert got["manifest"] == str(folder / MANIFEST_NAME)
    entries = {e["name"]: e for e in json.loads((folder / MANIFEST_NAME).read_text())["models"]}
    assert entries[out.name]["sha256"] == file_sha256(out) and entries[out.name]["variant"] == "no_physics"
    assert [entries[e["name"]] for e in before] == before
    export.load_predictor(out)  # the manifest check passes
