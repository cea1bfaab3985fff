"""The run folder's plots are one set for every cell: the shape seen from above (and from the front for 3D keypoints),
the error, and one twist panel per arm of the cell; the old plots_dual command points to the new one."""

import subprocess
import sys

import numpy as np
import pytest

from coiler.cells import load_cell
from coiler.loop import TickRecord
from coiler.plots import shape_figure, write_plots


def _ticks(d: int, n_u: int, grippers: int) -> list[TickRecord]:
    kp = np.linspace(0.0, 0.5, 13)[:, None] * np.ones((1, d))
    grip = np.zeros(3) if grippers == 1 else np.zeros((grippers, 3))
    return [TickRecord(k=k, time_s=0.1 * k, keypoints_m=kp, confidence=np.ones(13), sensor_status="ok", twist=np.full(n_u, 0.01 * k),
                       controller_status="ok", joint_positions_rad=np.zeros(6), joint_velocities_rad_s=np.zeros(6),
                       gripper_position_m=grip, timings_ms={}, compute_ms=1.0, missed_deadlines=0, truth_keypoints_m=kp,
                       shape_error_m=0.01 / (k + 1)) for k in range(5)]


@pytest.mark.parametrize("cell, views, clip", [("planar", 1, np.zeros(2)), ("dual", 2, None)])
def test_every_cell_gets_its_plots(tmp_path, cell, views, clip):
    c = load_cell(cell)
    ticks = _ticks(c.dimension, c.n_u, c.n_arms)
    write_plots(tmp_path, ticks, ticks[0].keypoints_m + 0.01, 0.01, c, clip)
    for name in ("shape.png", "error.png", "twist.png"):
        assert (tmp_path / name).stat().st_size > 1000
    fig = shape_figure(ticks[0].keypoints_m, ticks[-1].keypoints_m)
    assert len(fig.axes) == views  # top view; 3D keypoints: and the side view


def test_the_old_picture_command_points_to_the_new_one():
    run = subprocess.run([sys.executable, "-m", "coiler.plots_dual", "run", "out.png"], capture_output=True, text=True)
    assert run.returncode == 2 and run.stderr.strip() == "coiler.plots_dual moved: python -m coiler.plots RUN_DIR OUT.png"
