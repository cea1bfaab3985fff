"""The two-arm cell's tasks: the shipped table1_* load as 3D tasks of the untrained fiber, remake from their recorded
command, and hold the shapes the issue asks for; a task of the wrong cell or shape is a one-line error."""

from __future__ import annotations

import shlex

import numpy as np
import pytest
import yaml

from coiler.cli import main
from coiler.core.config import config_root
from coiler.core.errors import ConfigError
from coiler.tasks import load_task

TABLE1 = [f"table1_{c}" for c in "abcde"]


def _dual_body(**over):
    body = {"name": "t", "fiber": "fiber_0p6", "cell": "dual", "dimension": 3,
            "target_m": [[-0.2 + 0.4 * i / 12, 0.3, 0.3] for i in range(13)],
            "recorded_path": [{"arms": [{"position_m": [-0.2, 0.3, 0.4]}, {"position_m": [0.2, 0.3, 0.4], "rotation_rad": [0.5, 0, 0]}]}]}
    body.update(over)
    return body


def _write(tmp_path, body):
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(body))
    return str(path)


def test_dual_task_defaults(tmp_path):
    task = load_task(_write(tmp_path, _dual_body()))
    cfg = task.config
    assert (task.cell, cfg.dimension, task.n_u) == ("dual", 3, 12)
    assert cfg.target.shape == (13, 3) and len(cfg.workspace_min_m) == 3
    assert cfg.initial.span_m == 0.40 and cfg.initial.position_jitter_m > 0
    assert cfg.recorded_path[0].arms[1].rotation_rad == (0.5, 0.0, 0.0)
    planar = load_task("case1")
    assert (planar.cell, planar.n_u) == ("planar", 3)


@pytest.mark.parametrize("over, fragment", [
    ({"dimension": 2}, "cell 'dual' takes dimension 3"),
    ({"cell": "planar"}, "cell 'planar' takes dimension 2"),
    ({"target_m": [[0.0, 0.3]] * 13}, "row 0 has 2 coordinates, expected 3"),
    ({"target_m": [[0.0, 0.3, 0.3]] * 12}, "has 12 keypoints"),
    ({"initial": {"curvature_1_m": 3.0}}, "starts from a HangingArc"),
    ({"recorded_path": [{"x_m": 0.1, "y_m": 0.2}]}, "waypoints are DualWaypoints"),
    ({"recorded_path": [{"arms": [{"position_m": [0, 0]}, {"position_m": [0, 0, 0]}]}]}, "recorded_path"),
    ({"recorded_path": [{"arms": [{"position_m": [0, 0, 0], "rotation_rad": [4, 0, 0]}, {"position_m": [0, 0, 0]}]}]}, "must be <= pi"),
    ({"workspace_min_m": [0.0, 0.0]}, "expected 3 values"),
    ({"initial": {"span_m": 2.0}}, "span_m"),
])
def test_bad_dual_task_files(tmp_path, over, fragment):
    with pytest.raises(ConfigError) as info:
        load_task(_write(tmp_path, _dual_body(**over)))
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_planar_task_with_dual_layout_is_refused(tmp_path):
    body = {"name": "t", "fiber": "fiber_0p6", "target_m": [[0.04 * i, 0.0] for i in range(13)], "initial": {"span_m": 0.4}}
    with pytest.raises(ConfigError, match="planar cell starts from a InitialLayout"):
        load_task(_write(tmp_path, body))


def test_run_refuses_a_task_of_the_other_cell(capsys):
    assert main(["run", "--task", "case1", "--cell", "dual", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "for the planar cell" in err[0]
    assert main(["run", "--task", "table1_a", "--cell", "planar", "--json"]) == 2
    assert "for the dual cell" in capsys.readouterr().err


@pytest.mark.parametrize("name", TABLE1)
def test_shipped_table1_tasks(name):
    task = load_task(name)
    cfg = task.config
    assert (task.cell, cfg.dimension, task.fiber.name) == ("dual", 3, "fiber_untrained_3d")
    assert cfg.target.shape == (13, 3) and cfg.made_by.startswith("coiler make-task --cell dual ")
    assert cfg.recorded_path and np.all(cfg.target[:, 2] > 0.0)
    # the end keypoints are where the last waypoint put the grippers (the fiber's ends are held at the TCPs)
    last = cfg.recorded_path[-1].arms
    assert np.linalg.norm(cfg.target[0] - last[0].position_m) < 0.005
    assert np.linalg.norm(cfg.target[-1] - last[1].position_m) < 0.005


def _crossings_2d(a: np.ndarray) -> int:
    """Proper crossings of a 2D polyline with itself (non-adjacent segments)."""
    def cross(o, p, q):
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])
    n = 0
    for i in range(len(a) - 1):
        for j in range(i + 2, len(a) - 1):
            p1, p2, q1, q2 = a[i], a[i + 1], a[j], a[j + 1]
            if cross(p1, p2, q1) * cross(p1, p2, q2) < 0 and cross(q1, q2, p1) * cross(q1, q2, p2) < 0:
                n += 1
    return n


def test_table1_has_an_out_of_plane_loop_and_a_twisted_s():
    loop = load_task("table1_c").config.target
    # a coil turn: seen from the front (x-z) the fiber crosses itself, and the crossing strands are apart in y (3D)
    assert _crossings_2d(loop[:, [0, 2]]) >= 1
    assert np.ptp(loop[:, 1]) > 0.08
    s = load_task("table1_d").config.target
    # a twisted S: seen from above the fiber swings to both sides of the chord between the grippers
    chord = s[-1, :2] - s[0, :2]
    rel = s[1:-1, :2] - s[0, :2]
    side = chord[0] * rel[:, 1] - chord[1] * rel[:, 0]
    assert side.max() > 0.02 * np.linalg.norm(chord) and side.min() < -0.02 * np.linalg.norm(chord)
    d = load_task("table1_d").config.recorded_path[-1].arms
    assert d[0].rotation_rad[0] * d[1].rotation_rad[0] < 0  # rolled about the fiber axis in opposite senses


def test_shipped_target_is_what_its_command_makes(tmp_path, capsys):
    """table1_d remade from its made_by command gives the stored target (deterministic rig, nominal fiber)."""
    task = load_task("table1_d")
    argv = shlex.split(task.config.made_by)[1:] + ["--out", str(tmp_path / "again.yaml")]
    assert main(argv) == 0
    again = yaml.safe_load((tmp_path / "again.yaml").read_text())
    assert np.max(np.abs(np.asarray(again["target_m"]) - task.config.target)) < 2e-5
    assert again["recorded_path"] == yaml.safe_load((config_root() / "tasks" / "table1_d.yaml").read_text())["recorded_path"]


@pytest.mark.parametrize("path, extra, fragment", [
    ("-0.3 0.3 0.4 0 0 0 | 0.3 0.3 0.4 0 0 0", [], "would overstretch the fiber"),
    ("-0.1 0.3 0.4 0 0 0 | 0.1 0.3 -0.1 0 0 0", [], "outside the cell's gripper box"),
    ("-0.1 0.3 0.4 0 0 0", [], "expected 'x y z rx ry rz | x y z rx ry rz'"),
    ("0.1 0.3 0.4 0 0 0 | -0.1 0.3 0.4 0 0 0", [], "the arms would collide"),
    ("0.40 0.65 0.60 0 0 0 | 0.45 0.30 0.40 0 0 0", [], "arm 0 cannot reach"),
    ("-0.1 0.3 0.4 0 0 0 | 0.1 0.3 0.4 0 0 0", ["--cell", "planar"], "add --cell dual"),
])
def test_make_task_dual_bad_paths(tmp_path, capsys, path, extra, fragment):
    out = tmp_path / "x.yaml"
    argv = ["make-task", "--cell", "dual", "--name", "x", "--fiber", "fiber_0p6", "--path", path, "--settle", "0", "--out", str(out)]
    if extra:
        argv = [a for a in argv if a not in ("--cell", "dual")] + extra
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("make-task: waypoint")]
    assert len(err) == 1 and fragment in err[0], err  # one line (besides the progress of the waypoints driven)
    assert not out.exists()
