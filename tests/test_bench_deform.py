"""`coiler bench deform` on a tiny synthetic set whose "stay" error is known by hand, and the hold-out rule: the
source's evaluation recordings import only as a test split."""

import json

import numpy as np
import pytest

from coiler.cli import main

N, T, RATE = 6, 100, 100.0  # 6 markers (ends: 0, 1 and 4, 5), 1 s at 100 Hz
SPEED = 0.3  # m/s: every marker of an eval recording translates along x


def _chain():
    x = np.zeros((N, 3))
    x[:, 0] = np.cumsum([0.0, 0.02, 0.1, 0.1, 0.1, 0.02])
    x[:, 2] = 0.5
    return x


def _write(folder):
    rng = np.random.default_rng(0)
    t = np.arange(T)[:, None, None] / RATE
    train = []
    for _ in range(8):  # rigid motions of the chain: a translation and a sway
        vel = rng.uniform(-0.3, 0.3, 3)
        sway = 0.05 * np.sin(2 * np.pi * t * rng.uniform(0.5, 1.5) + rng.uniform(0, 6)) * np.array([0.0, 1.0, 0.0])
        train.append(_chain()[None] + vel * t + sway)
    evals = [_chain()[None] + np.array([SPEED, 0.0, 0.0]) * t + 0.01 * k for k in range(2)]
    for name, xs, ids in (("dlo1_train", train, range(8)), ("dlo1_eval", evals, (100, 101))):
        np.savez(folder / f"{name}.npz", positions_m=np.stack(xs).astype(np.float32), rate_hz=np.float64(RATE),
                 file_ids=np.array(list(ids)))


def test_stay_error_is_the_hand_computed_one_and_trained_variants_report_mean_and_std(tmp_path, capsys):
    """At 10 Hz: 10 samples per recording, the first m+1 = 3 given; stay keeps the 2 free markers at sample 2 while
    the recording moves on, so their x error is SPEED·Δt·j at predicted step j = 1..7 and the others are 0:
    L1 = (2 free markers / 6) · (1 of 3 coordinates) · SPEED · 0.1 s · mean(1..7) = (1/9) · 0.3 · 0.1 · 4 m."""
    data = tmp_path / "deform"
    data.mkdir()
    _write(data)
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("model: {history: 2, hidden: 8, message_steps: 1, control_edges_all: true,\n"
                   "        structure: {fit_iterations: 3, fit_windows: 16}}\n"
                   "training: {epochs: 1, val_metric: deform, val_horizon: 3, data_rollout_steps: 2, physics: {enabled: false}}\n")
    code = main(["bench", "deform", "--dlos", "1", "--seeds", "2", "--variants", "stay,ridge,structured",
                 "--config", str(cfg), "--data-dir", str(data), "--out", str(tmp_path / "runs"), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    row = out["dlos"]["1"]
    assert row["stay"]["deform_l1_cm_mean"] == pytest.approx(100 * 0.3 * 0.1 * 4 / 9, abs=1e-3)  # 1.333 cm
    assert row["stay"]["deform_l1_cm_std"] == 0.0
    assert row["test_set"].startswith("the source's eval") and row["recordings"]["test"] == 2
    assert row["recordings"]["train"] + row["recordings"]["val"] == 8 and row["recordings"]["val"] >= 1
    assert row["ridge"]["deform_l1_cm_mean"] < row["stay"]["deform_l1_cm_mean"]  # a translation is linear
    s = row["structured"]
    assert len(s["deform_l1_cm_seeds"]) == 2 and s["deform_l1_cm_std"] >= 0.0
    assert s["deform_l1_cm_mean"] == pytest.approx(np.mean(s["deform_l1_cm_seeds"]), abs=1e-4) and s["n_seeds"] == 2
    # --score-only never trains: the two checkpoints are scored again, a third seed is counted as missing
    assert main(["bench", "deform", "--dlos", "1", "--seeds", "3", "--variants", "structured,no_physics", "--score-only",
                 "--config", str(cfg), "--data-dir", str(data), "--out", str(tmp_path / "runs"), "--json"]) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["dlos"]["1"]
    assert again["structured"]["deform_l1_cm_seeds"] == s["deform_l1_cm_seeds"] and again["no_physics"] == {"n_seeds": 0}
    assert not (tmp_path / "runs" / "10hz" / "dlo1" / "structured_s2.ckpt").exists()


def test_without_an_eval_file_the_test_set_is_held_out_training_recordings(tmp_path, capsys):
    data = tmp_path / "deform"
    data.mkdir()
    _write(data)
    (data / "dlo1_eval.npz").unlink()
    assert main(["bench", "deform", "--dlos", "1", "--seeds", "1", "--variants", "stay", "--data-dir", str(data),
                 "--out", str(tmp_path / "runs"), "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["dlos"]["1"]
    assert row["test_set"].startswith("held-out training recordings")
    assert row["recordings"]["train"] + row["recordings"]["val"] + row["recordings"]["test"] == 8 and row["recordings"]["test"] >= 1


def test_eval_recordings_import_only_as_a_test_split(tmp_path, capsys):
    data = tmp_path / "deform"
    data.mkdir()
    _write(data)
    for split in ("seeded", "train", "val"):
        code = main(["import", "--positions", str(data / "dlo1_eval.npz"), "--driven", "0,1,-2,-1", "--split", split,
                     "--out", str(tmp_path / "e.h5")])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "--split test" in err[0]
    assert main(["import", "--positions", str(data / "dlo1_eval.npz"), "--driven", "0,1,-2,-1", "--split", "test",
                 "--out", str(tmp_path / "e.h5")]) == 0


def test_bad_cable_list_is_one_line(tmp_path, capsys):
    assert main(["bench", "deform", "--dlos", "7", "--data-dir", str(tmp_path)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
