"""Bad input → exactly one line on stderr naming the file/field and what was expected, exit code 2, nothing run.

One case per defect found by trying coiler as a careless user would (the table of issue 10): files that are not UTF-8,
inverted workspace bounds, out-of-range CLI numbers, output paths that cannot be written (checked before any work),
empty name lists, a model with wrong output shapes or of another fiber length, random bytes as data, absurd physics.
In-process (`coiler.cli.main`) for speed; a few subprocess cases check that nothing else (a traceback, the pybullet
banner) reaches stderr.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from coiler.cli import main
from coiler.core.config import config_root

ROOT = Path(__file__).resolve().parents[1]


def make_bad_shape_model(path: Path) -> Path:
    """A TorchScript file with valid coiler metadata (N=13, d=2, n_u=3) whose outputs have the wrong shapes."""
    extra = {"metadata.json": ""}
    torch.jit.load(str(ROOT / "coiler/models/pignn_fiber_0p6.pt"), _extra_files=extra)

    class Bad(torch.nn.Module):
        def forward(self, h: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
            return torch.zeros(5, 3)

        @torch.jit.export
        def predict_with_jacobian(self, h: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            return torch.zeros(5, 3), torch.zeros(2, 2)

        @torch.jit.export
        def batched(self, h: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            return torch.zeros(1, 5, 3), torch.zeros(1, 2, 2)

    torch.jit.save(torch.jit.script(Bad()), str(path), _extra_files={"metadata.json": extra["metadata.json"]})
    return path


class _Evil:
    """Unpickling this runs a shell command that creates a file (what a crafted .ckpt could do)."""

    def __init__(self, target: Path):
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch {self.target}",))


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("bad_input")
    task = yaml.safe_load((config_root() / "tasks/case1.yaml").read_text())
    fiber = yaml.safe_load((config_root() / "fibers/fiber_0p6.yaml").read_text())

    def write(name: str, doc: dict) -> str:
        (d / name).write_text(yaml.safe_dump(doc))
        return str(d / name)

    (d / "latin1.yaml").write_bytes(b"name: caf\xe9\nfiber: fiber_0p6\n")
    fx = {"d": d, "latin1": str(d / "latin1.yaml")}
    fx["latin1_fiber_task"] = write("latin1_fiber_task.yaml", {**task, "fiber": fx["latin1"]})
    fx["inverted"] = write("inverted.yaml", {**task, "workspace_min_m": [0.8, 0.8], "workspace_max_m": [-0.6, -0.05]})
    fx["nan_weights"] = write("nanw.yaml", {**task, "keypoint_weights": [float("nan")] * 13})
    fx["zero_weights"] = write("zerow.yaml", {**task, "keypoint_weights": [0.0] * 13})
    far = [list(p) for p in task["target_m"]]
    far[9][1] = -1e20
    fx["far_target"] = write("far.yaml", {**task, "target_m": far})
    stretched = [[x * 1.5, y * 1.5] for x, y in task["target_m"]]
    fx["stretched_target"] = write("stretched.yaml", {**task, "target_m": stretched})
    for key, field, value in (("e_fiber", "youngs_modulus_pa", 1e20), ("rho_fiber", "density_kg_m3", 1e9)):
        path = write(f"{key}.yaml", {**fiber, field: value})
        fx[key] = write(f"{key}_task.yaml", {**task, "fiber": path})
    (d / "afile").write_text("x")
    (d / "adir").mkdir()
    (d / "adir.yaml").mkdir()
    (d / "random.bin").write_bytes(bytes(range(256)) * 16)
    fx["bad_model"] = str(make_bad_shape_model(d / "badshape.pt"))
    fx["pwned"] = d / "PWNED"
    torch.save({"format": "coiler-pignn-checkpoint", "x": _Evil(fx["pwned"])}, d / "evil.ckpt")
    fx["evil"] = str(d / "evil.ckpt")
    assert main(["collect", "--samples", "120", "--traj-len", "20", "--out", str(d / "ds.h5")]) == 0
    fx["ds"] = str(d / "ds.h5")
    # issue 15: a fiber whose name says another length than its length_m; a recording too short to adapt from
    fx["name_length_fiber"] = write("fiber_0p8_x.yaml", {**fiber, "name": "fiber_0p8_x", "length_m": 0.6})
    fx["name_length_task"] = write("name_length_task.yaml", {**task, "fiber": fx["name_length_fiber"]})
    assert main(["collect", "--seconds", "2", "--out", str(d / "short.h5")]) == 0
    fx["short"] = str(d / "short.h5")
    return fx


def F(key):  # a fixture path, resolved when the case runs
    return lambda fx: fx[key]


def P(name):  # a path in the fixture folder
    return lambda fx: str(fx["d"] / name)


RUNS = ["--runs", P("runs")]
ADAPT_06 = ["--model", str(ROOT / "coiler/models/pignn_fiber_0p6.pt")]
CASES = [
    # (id, argv, text the one line must contain)
    ("task-not-utf8", ["run", "--task", F("latin1")], "not UTF-8"),
    ("fiber-not-utf8", ["run", "--task", F("latin1_fiber_task")], "not UTF-8"),
    ("predictor-config-not-utf8", ["train", "--data", F("ds"), "--config", F("latin1"), "--out", P("tr")], "not UTF-8"),
    ("camera-not-utf8", ["calibrate", "--camera", F("latin1"), "--out", P("c.json")], "not UTF-8"),
    ("perception-not-utf8", ["calibrate", "--perception", F("latin1"), "--out", P("c.json")], "not UTF-8"),
    ("inverted-workspace", ["run", "--task", F("inverted"), "--duration", "0.3", *RUNS], "workspace_max_m.x"),
    ("far-target-keypoint", ["run", "--task", F("far_target"), *RUNS], "target_m"),
    ("stretched-target", ["run", "--task", F("stretched_target"), *RUNS], "marker spacing"),
    ("validate-nan-force-ratio", ["validate", "slide", "--force-ratio", "nan"], "--force-ratio"),
    ("nan-keypoint-weights", ["run", "--task", F("nan_weights"), *RUNS], "keypoint_weights"),
    ("zero-keypoint-weights", ["run", "--task", F("zero_weights"), *RUNS], "keypoint_weights"),
    ("absurd-youngs-modulus", ["run", "--task", F("e_fiber"), *RUNS], "youngs_modulus_pa"),
    ("absurd-density", ["run", "--task", F("rho_fiber"), *RUNS], "density_kg_m3"),
    ("negative-seed", ["run", "--task", "case1", "--seed", "-1", *RUNS], "--seed"),
    ("seed-not-int", ["run", "--task", "case1", "--seed", "1.5", *RUNS], "--seed"),
    ("duration-nan", ["run", "--task", "case1", "--duration", "nan", *RUNS], "--duration"),
    ("duration-inf", ["run", "--task", "case1", "--duration", "inf", *RUNS], "--duration"),
    ("duration-zero", ["run", "--task", "case1", "--duration", "0", *RUNS], "--duration"),
    ("duration-negative", ["run", "--task", "case1", "--duration", "-1", *RUNS], "--duration"),
    ("run-runs-is-file", ["run", "--task", "case1", "--runs", P("afile")], "--runs"),
    ("run-runs-under-file", ["run", "--task", "case1", "--runs", P("afile/sub")], "--runs"),
    ("run-model-missing", ["run", "--task", "case1", "--model", P("nope.pt"), *RUNS], "--model"),
    ("run-unknown-controller", ["run", "--task", "case1", "--controller", "magic", *RUNS], "magic"),
    ("trials-runs-is-file", ["trials", "--tasks", "case1", "--controllers", "fkm", "--seeds", "1", "--runs", P("afile")], "--runs"),
    ("trials-empty-tasks", ["trials", "--tasks", "", "--controllers", "fkm", "--seeds", "1", *RUNS], "--tasks"),
    ("trials-empty-controllers", ["trials", "--tasks", "case1", "--controllers", ",", "--seeds", "1", *RUNS], "--controllers"),
    ("trials-zero-seeds", ["trials", "--tasks", "case1", "--seeds", "0", *RUNS], "--seeds"),
    ("make-task-path-nan", ["make-task", "--name", "x", "--path", "nan 0.3 1", "--out", P("x.yaml")], "--path"),
    ("make-task-negative-tolerance", ["make-task", "--name", "x", "--path", "0.25 0.42 1.2", "--tolerance", "-1",
                                      "--out", P("x.yaml")], "tolerance_m"),
    ("make-task-out-is-dir", ["make-task", "--name", "x", "--path", "0.25 0.42 1.2", "--out", P("adir.yaml")], "--out"),
    ("make-task-bad-name", ["make-task", "--name", "a/b", "--path", "0.25 0.42 1.2", "--out", P("x.yaml")], "--name"),
    ("run-wrong-shape-model", ["run", "--task", "case1", "--model", F("bad_model"), "--duration", "0.3", *RUNS], "returns shapes"),
    ("bench-predictor-wrong-shape-model", ["bench", "predictor", "--model", F("bad_model"), "--iterations", "2"], "returns shapes"),
    ("eval-model-wrong-shape-model", ["eval-model", "--data", F("ds"), "--pignn", F("bad_model")], "returns shapes"),
    ("eval-model-other-fiber-length", ["eval-model", "--data", F("ds"), "--pignn", str(ROOT / "coiler/models/pignn_fiber_1p0.pt")],
     "1.00 m fiber"),
    ("eval-model-horizon-zero", ["eval-model", "--data", F("ds"), "--horizon", "0"], "--horizon"),
    ("collect-from-npz-random-bytes", ["collect", "--from-npz", P("random.bin"), "--out", P("o.h5")], "random.bin"),
    ("collect-out-is-dir", ["collect", "--samples", "60", "--traj-len", "20", "--out", P("adir")], "--out"),
    ("collect-negative-length", ["collect", "--samples", "60", "--traj-len", "20", "--length-m", "-1", "--out", P("o.h5")],
     "length_m"),
    ("collect-absurd-stiffness-scale", ["collect", "--samples", "60", "--stiffness-scale", "1e12", "--out", P("o.h5")],
     "youngs_modulus_pa"),
    ("collect-negative-noise", ["collect", "--samples", "60", "--noise-m", "-0.1", "--out", P("o.h5")], "--noise-m"),
    ("collect-zero-samples", ["collect", "--samples", "0", "--out", P("o.h5")], "--samples"),
    ("export-out-is-dir", ["export", "--checkpoint", F("evil"), "--out", P("adir")], "--out"),
    ("fit-fkm-out-is-dir", ["fit-fkm", "--data", F("ds"), "--out", P("adir")], "--out"),
    ("train-out-is-file", ["train", "--data", F("ds"), "--out", P("afile"), "--epochs", "1", "--quiet"], "--out"),
    ("train-zero-epochs", ["train", "--data", F("ds"), "--out", P("tr"), "--epochs", "0"], "--epochs"),
    ("calibrate-out-is-dir", ["calibrate", "--out", P("adir")], "--out"),
    ("demo-out-is-file", ["demo", "--out", P("afile")], "--out"),
    ("bench-rig-negative-seconds", ["bench", "rig", "--seconds", "-1"], "--seconds"),
    ("bench-rig-zero-frames", ["bench", "rig", "--frames", "0"], "--frames"),
    ("bench-perception-zero-frames", ["bench", "perception", "--frames", "0"], "--frames"),
    ("bench-predictor-zero-iterations", ["bench", "predictor", "--iterations", "0"], "--iterations"),
    ("bench-predictor-negative-warmup", ["bench", "predictor", "--warmup", "-1"], "--warmup"),
    ("bench-mpc-zero-problems", ["bench", "mpc", "--problems", "0"], "--problems"),
    ("bench-mpc-negative-ticks", ["bench", "mpc", "--ticks", "-1"], "--ticks"),
    ("bench-mpc-dual-not-a-problem-file", ["bench", "mpc", "--cell", "dual", "--problems-file", P("afile")], "not a readable problem file"),
    ("bench-mpc-dual-zero-repeat", ["bench", "mpc", "--cell", "dual", "--repeat", "0"], "--repeat"),
    ("bench-loop-negative-seeds", ["bench", "loop", "--seeds", "-1", *RUNS], "--seeds"),
    ("bench-loop-empty-tasks", ["bench", "loop", "--tasks", ",", *RUNS], "--tasks"),
    ("bench-loop-unknown-controller", ["bench", "loop", "--controller", "magic", *RUNS], "magic"),
    ("crafted-checkpoint-export", ["export", "--checkpoint", F("evil"), "--out", P("e.pt")], "evil.ckpt"),
    ("crafted-checkpoint-eval-model", ["eval-model", "--data", F("ds"), "--pignn", F("evil")], "evil.ckpt"),
    ("missing-required-argument", ["run"], "--task"),
    # issue 15: fiber files that mean what they say, adaptation inputs
    ("fiber-name-contradicts-length-run", ["run", "--task", F("name_length_task"), *RUNS], "says 0.8 m"),
    ("fiber-name-contradicts-length-collect", ["collect", "--fiber", F("name_length_fiber"), "--samples", "30",
                                               "--traj-len", "10", "--out", P("o.h5")], "says 0.8 m"),
    ("fiber-name-contradicts-length-adapt", ["adapt", *ADAPT_06, "--fiber", F("name_length_fiber"), "--data", F("ds"),
                                             "--out", P("a.pt")], "says 0.8 m"),
    ("adapt-model-other-cell", ["adapt", "--model", str(ROOT / "coiler/models/pignn_fiber_0p6_dual.pt"), "--fiber", "fiber_0p6",
                                "--data", F("ds"), "--out", P("a.pt")], "cell dual_two_arm"),
    ("adapt-model-other-length", ["adapt", "--model", str(ROOT / "coiler/models/pignn_fiber_1p0.pt"), "--fiber", "fiber_0p6",
                                  "--data", F("ds"), "--out", P("a.pt")], "another length"),
    ("adapt-recording-of-other-fiber", ["adapt", *ADAPT_06, "--fiber", "fiber_1p0", "--data", F("ds"), "--out", P("a.pt")],
     "does not fit the fiber"),
    ("adapt-recording-too-short", ["adapt", *ADAPT_06, "--fiber", "fiber_0p6", "--data", F("short"), "--out", P("a.pt")],
     "too short to adapt from"),
    ("adapt-seconds-used-too-short", ["adapt", *ADAPT_06, "--fiber", "fiber_0p6", "--data", F("ds"), "--out", P("a.pt"),
                                      "--seconds-used", "1"], "too short to adapt from"),
    ("run-model-other-length", ["run", "--task", "case1", "--model", str(ROOT / "coiler/models/pignn_fiber_1p0.pt"), *RUNS],
     "1.00 m fiber"),
    ("collect-seconds-and-samples", ["collect", "--seconds", "10", "--samples", "100", "--out", P("o.h5")], "--seconds"),
    ("collect-seconds-too-short", ["collect", "--seconds", "0.5", "--out", P("o.h5")], "--seconds"),
    ("bench-adapt-unknown-start", ["bench", "adapt", "--starts", "magic", "--out", P("ba")], "magic"),
    ("bench-soak-baseline-not-before-last", ["bench", "soak", "--trials", "5", "--baseline", "5", *RUNS], "--baseline"),
    ("bench-soak-one-trial", ["bench", "soak", "--trials", "1", *RUNS], "--trials"),
    ("bench-soak-unknown-controller", ["bench", "soak", "--controllers", "magic", *RUNS], "magic"),
    ("bench-soak-planar-controller-on-dual-task", ["bench", "soak", "--tasks", "table1_a", "--controllers", "rod_physical", *RUNS],
     "planar only"),
]


def _argv(fx, argv) -> list[str]:
    return [a(fx) if callable(a) else a for a in argv]


@pytest.mark.parametrize("argv, needle", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_2(fx, capsys, argv, needle):
    rc = main(_argv(fx, argv))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("coiler: error: ") and needle in lines[0], lines[0]


def test_crafted_checkpoint_runs_nothing(fx, capsys):
    """A pickle that would create a file is refused before any of it runs, by every command that reads a .ckpt."""
    for argv in (["export", "--checkpoint", fx["evil"], "--out", str(fx["d"] / "e.pt")],
                 ["eval-model", "--data", fx["ds"], "--pignn", fx["evil"]]):
        assert main(argv) == 2
    assert "holds objects other than tensors" in capsys.readouterr().err
    assert not fx["pwned"].exists()
    # the pickle is live: loaded the unsafe way it does create the file (so the test above can fail)
    torch.load(fx["evil"], weights_only=False)
    assert fx["pwned"].exists()
    fx["pwned"].unlink()


def test_refused_inputs_leave_no_output(fx):
    """Checks come before work: a refused make-task writes no task file; a refused run makes no run folder."""
    main(["make-task", "--name", "x", "--path", "0.25 0.42 1.2", "--tolerance", "-1", "--out", str(fx["d"] / "never.yaml")])
    main(["run", "--task", fx["inverted"], "--runs", str(fx["d"] / "never_runs")])
    main(["run", "--task", "case1", "--model", fx["bad_model"], "--runs", str(fx["d"] / "never_runs2")])
    assert not (fx["d"] / "never.yaml").exists()
    assert not (fx["d"] / "never_runs").exists() and not (fx["d"] / "never_runs2").exists()


SUBPROCESS_CASES = [
    ("run-wrong-shape-model", ["run", "--task", "case1", "--model", F("bad_model"), "--duration", "0.3", *RUNS]),
    ("run-inverted-workspace", ["run", "--task", F("inverted"), *RUNS]),
    ("make-task-negative-tolerance", ["make-task", "--name", "x", "--path", "0.3 0.3 1", "--tolerance", "-1", "--out", P("x.yaml")]),
    ("calibrate-camera-not-utf8", ["calibrate", "--camera", F("latin1"), "--out", P("c.json")]),
]


@pytest.mark.parametrize("argv", [c[1] for c in SUBPROCESS_CASES], ids=[c[0] for c in SUBPROCESS_CASES])
def test_bad_input_whole_stderr_is_one_line(fx, argv):
    """As a user sees it: the whole stderr of the process is the one line (no traceback, no pybullet banner)."""
    proc = subprocess.run([sys.executable, "-m", "coiler.cli", *_argv(fx, argv)], capture_output=True, text=True, timeout=120)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("coiler: error: "), proc.stderr


def test_checkpoint_is_plain_data(tmp_path):
    """save_checkpoint writes only tensors and plain data: it loads with weights_only=True and rebuilds the model."""
    from coiler.core.config import load_named
    from coiler.predictor.config import PredictorConfig
    from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, PLANAR_TWIST, DatasetMeta
    from coiler.predictor.train import build_model, load_checkpoint, save_checkpoint

    cfg = load_named(PredictorConfig, "predictor", "default")
    meta = DatasetMeta(N=13, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), control_layout=tuple(PLANAR_TWIST),
                       control_names=tuple(PLANAR_CONTROL_NAMES), fiber={"name": "fiber_0p6", "length_m": 0.6})
    model = build_model(meta, cfg)
    import numpy as np

    save_checkpoint(tmp_path / "m.ckpt", model, meta, cfg, {"best_val_cm": np.float64(0.5), "log": [{"epoch": 1}]})
    blob = torch.load(tmp_path / "m.ckpt", weights_only=True)
    assert json.loads(blob["info_json"])["best_val_cm"] == 0.5
    model2, meta2, cfg2, info = load_checkpoint(tmp_path / "m.ckpt")
    assert meta2 == meta and cfg2 == cfg and info["log"] == [{"epoch": 1}]
    for (k, a), (_, b) in zip(model.state_dict().items(), model2.state_dict().items()):
        assert torch.equal(a, b), k


def test_version1_checkpoint_upgrades(tmp_path):
    """A version-1 checkpoint (a full pickle with numpy scalars) is refused, and converts to version 2 on request."""
    from dataclasses import asdict

    import numpy as np

    from coiler.core.config import load_named
    from coiler.core.errors import DataError
    from coiler.predictor.config import PredictorConfig
    from coiler.predictor.dataset import PLANAR_CONTROL_NAMES, PLANAR_TWIST, DatasetMeta
    from coiler.predictor.train import build_model, load_checkpoint
    from coiler.predictor.upgrade_checkpoint import main as upgrade_main

    cfg = load_named(PredictorConfig, "predictor", "default")
    meta = DatasetMeta(N=13, d=2, n_u=3, dt_s=0.1, fixed_nodes=(0,), control_layout=tuple(PLANAR_TWIST),
                       control_names=tuple(PLANAR_CONTROL_NAMES), fiber={"name": "fiber_0p6", "length_m": 0.6})
    model = build_model(meta, cfg)
    torch.save({"format": "coiler-pignn-checkpoint", "state_dict": model.state_dict(), "meta": asdict(meta),
                "config": cfg.model_dump(), "info": {"best_val_cm": np.float64(0.7)}}, tmp_path / "v1.ckpt")
    with pytest.raises(DataError, match="upgrade_checkpoint"):
        load_checkpoint(tmp_path / "v1.ckpt")
    assert upgrade_main([str(tmp_path / "v1.ckpt"), str(tmp_path / "v2.ckpt")]) == 0
    model2, _, _, info = load_checkpoint(tmp_path / "v2.ckpt")
    assert info["best_val_cm"] == 0.7
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), model2.state_dict().values()))


def test_output_checks_create_nothing_and_refuse_unwritable(tmp_path, monkeypatch):
    """check_writable_dir/file: a new nested folder is fine and not created; a file parent, a folder where a file is
    expected and an unwritable folder are refused (os.access stubbed: the tests may run as root, who may write anywhere)."""
    from coiler.core.checks import check_writable_dir, check_writable_file
    from coiler.core.errors import UsageError

    assert check_writable_dir(tmp_path / "a/b/c") == tmp_path / "a/b/c" and not (tmp_path / "a").exists()
    assert check_writable_file(tmp_path / "x/y.h5", suffixes=(".h5",)) and not (tmp_path / "x").exists()
    (tmp_path / "f").write_text("")
    for call in (lambda: check_writable_dir(tmp_path / "f"), lambda: check_writable_dir(tmp_path / "f/sub"),
                 lambda: check_writable_file(tmp_path), lambda: check_writable_file(tmp_path / "f/y.h5"),
                 lambda: check_writable_file(tmp_path / "y.txt", suffixes=(".h5",))):
        with pytest.raises(UsageError):
            call()
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(UsageError, match="not writable"):
        check_writable_dir(tmp_path / "new")
    with pytest.raises(UsageError, match="not writable"):
        check_writable_file(tmp_path / "out.json")
    assert main(["run", "--task", "case1", "--runs", str(tmp_path / "runs")]) == 2
