"""The two-arm cell's run-folder plots: the 3D shapes as two projections (top x-y, side x-z) and both arms' twists.

shape.png: target, initial, achieved (truth) and perceived keypoints with both grippers, seen from above and from the
front; error.png as the planar cell (`coiler.run_folder.write_error_plot`); twist.png: one panel per arm (v in m/s,
ω in rad/s). `shape_figure` also draws the README picture (`docs/img/`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from coiler.core.types import SPATIAL_TWIST
from coiler.loop import TickRecord
from coiler.run_folder import write_error_plot
from coiler.tasks import load_task

VIEWS = (("top (x-y)", 0, 1, "y (cm)"), ("side (x-z)", 0, 2, "z (cm)"))


def shape_figure(target_m: np.ndarray, achieved_m: np.ndarray, initial_m: np.ndarray | None = None,
                 perceived_m: np.ndarray | None = None, grippers_m: np.ndarray | None = None, title: str = ""):
    """A matplotlib figure of the (N, 3) shapes in the top and side projections (cm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    for ax, (name, i, j, ylabel) in zip(axes, VIEWS):
        ax.plot(target_m[:, i] * 100, target_m[:, j] * 100, "o-", color="tab:red", label="target")
        if initial_m is not None:
            ax.plot(initial_m[:, i] * 100, initial_m[:, j] * 100, ".--", color="0.6", label="initial")
        ax.plot(achieved_m[:, i] * 100, achieved_m[:, j] * 100, "s-", color="tab:green", ms=4, label="achieved (truth)")
        if perceived_m is not None:
            ax.plot(perceived_m[:, i] * 100, perceived_m[:, j] * 100, "x", color="tab:blue", label="perceived")
        if grippers_m is not None:
            ax.plot(grippers_m[:, i] * 100, grippers_m[:, j] * 100, "k^", label="grippers")
        ax.set_xlabel("x (cm)")
        ax.set_ylabel(ylabel)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_title(name, fontsize=10)
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def write_plots_dual(run_dir: Path, ticks: list[TickRecord], target_m: np.ndarray, tolerance_m: float) -> None:
    """shape.png, error.png and twist.png of a two-arm trial (matplotlib, headless Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first, last = ticks[0], ticks[-1]
    initial = first.truth_keypoints_m if first.truth_keypoints_m is not None else first.keypoints_m
    achieved = last.truth_keypoints_m if last.truth_keypoints_m is not None else last.keypoints_m
    fig = shape_figure(target_m, achieved, initial, last.keypoints_m, np.asarray(last.gripper_position_m).reshape(-1, 3),
                       "target vs achieved shape")
    fig.savefig(run_dir / "shape.png", dpi=110)
    plt.close(fig)

    write_error_plot(run_dir, ticks, tolerance_m)

    t = np.array([r.time_s for r in ticks])
    tw = np.stack([r.twist for r in ticks])
    fig, axes = plt.subplots(2, 1, figsize=(6, 5.5), sharex=True)
    for arm, ax in enumerate(axes):
        for c, name in enumerate(SPATIAL_TWIST):
            ax.step(t, tw[:, 6 * arm + c], where="post", label=name, ls="-" if c < 3 else "--")
        ax.set_ylabel(f"arm {arm} twist")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(run_dir / "twist.png", dpi=110)
    plt.close(fig)


def picture_from_run(run_dir: Path, out: Path, dpi: int = 80) -> Path:
    """A small PNG of a finished two-arm run: its task's target beside the achieved shape (truth at the last tick) and
    the initial shape, top and side views (the README picture: ``python -m coiler.plots_dual RUN_DIR OUT.png``)."""
    import matplotlib.pyplot as plt

    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    lines = (Path(run_dir) / "ticks.jsonl").read_text().splitlines()
    first, last = json.loads(lines[0]), json.loads(lines[-1])

    target = load_task(summary["task"]).config.target
    err = summary["final_shape_error_cm"]
    fig = shape_figure(target, np.asarray(last["truth_keypoints_m"]), np.asarray(first["truth_keypoints_m"]),
                       grippers_m=np.asarray(last["gripper_position_m"]),
                       title=f"{summary['task']} ({summary['controller']}, seed {summary['seed']}): "
                             f"error {err:.2f} cm at t = {last['time_s']:.1f} s")
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return Path(out)


if __name__ == "__main__":
    import sys

    print(picture_from_run(Path(sys.argv[1]), Path(sys.argv[2])))
