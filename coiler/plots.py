"""The run folder's plots, one set for every cell (matplotlib, headless Agg backend).

shape.png: the target, initial, achieved (truth) and perceived keypoints with the held points (the clip, the
grippers), seen from above, and for 3D keypoints also from the front (x-z); error.png: the shape error (truth) vs time
with the tolerance; twist.png: the commanded control, one panel per arm, labelled by the cell's control layout.
`picture_from_run` draws the README picture from a finished run: ``python -m coiler.plots RUN_DIR OUT.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from coiler.cells import CellConfig
from coiler.loop import TickRecord
from coiler.tasks import load_task

#: the projections of shape.png: (title, horizontal axis, vertical axis, label); 2D keypoints use the first alone
VIEWS = (("top (x-y)", 0, 1, "y (cm)"), ("side (x-z)", 0, 2, "z (cm)"))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def shape_figure(target_m: np.ndarray, achieved_m: np.ndarray, initial_m: np.ndarray | None = None,
                 perceived_m: np.ndarray | None = None, grippers_m: np.ndarray | None = None, title: str = "",
                 clip_m: np.ndarray | None = None, reel=None):
    """A matplotlib figure of the (N, d) shapes (cm): the top view, and the side view too for d = 3 (``reel``: a
    `coiler.core.reel.ReelConfig` drawn in the top view)."""
    plt = _pyplot()
    views = VIEWS[: target_m.shape[1] - 1]
    fig, axes = plt.subplots(1, len(views), figsize=(4.5 * len(views), 4), squeeze=False)
    for ax, (name, i, j, ylabel) in zip(axes[0], views):
        ax.plot(target_m[:, i] * 100, target_m[:, j] * 100, "o-", color="tab:red", label="target")
        if initial_m is not None:
            ax.plot(initial_m[:, i] * 100, initial_m[:, j] * 100, ".--", color="0.6", label="initial")
        ax.plot(achieved_m[:, i] * 100, achieved_m[:, j] * 100, "s-", color="tab:green", ms=4, label="achieved (truth)")
        if perceived_m is not None:
            ax.plot(perceived_m[:, i] * 100, perceived_m[:, j] * 100, "x", color="tab:blue", label="perceived")
        if grippers_m is not None:
            ax.plot(grippers_m[:, i] * 100, grippers_m[:, j] * 100, "k^", label="grippers")
        if clip_m is not None:
            ax.plot([clip_m[i] * 100], [clip_m[j] * 100], "ks", label="clip")
        if reel is not None and (i, j) == (0, 1):
            ax.add_patch(plt.Circle((reel.center_m[0] * 100, reel.center_m[1] * 100), reel.radius_m * 100, fc="0.85",
                                    ec="tab:blue", label="reel"))
        ax.set_xlabel("x (cm)")
        ax.set_ylabel(ylabel)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_title(name, fontsize=10)
    axes[0][0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def write_plots(run_dir: Path, ticks: list[TickRecord], target_m: np.ndarray, tolerance_m: float, cell: CellConfig,
                clip_m: np.ndarray | None = None, reel=None) -> None:
    """shape.png, error.png and twist.png of a trial on ``cell`` (``clip_m``: a fixed end to mark, if the cell has one)."""
    plt = _pyplot()
    first, last = ticks[0], ticks[-1]
    initial = first.truth_keypoints_m if first.truth_keypoints_m is not None else first.keypoints_m
    achieved = last.truth_keypoints_m if last.truth_keypoints_m is not None else last.keypoints_m
    fig = shape_figure(target_m, achieved, initial, last.keypoints_m, np.asarray(last.gripper_position_m).reshape(-1, 3),
                       "target vs achieved shape", clip_m, reel)
    fig.savefig(run_dir / "shape.png", dpi=110)
    plt.close(fig)

    write_error_plot(run_dir, ticks, tolerance_m)

    t = np.array([r.time_s for r in ticks])
    tw = np.stack([r.twist for r in ticks])
    fig, axes = plt.subplots(cell.n_arms, 1, figsize=(6, 1.0 + 2.5 * cell.n_arms), sharex=True, squeeze=False)
    start = 0
    for arm, (ax, spec) in enumerate(zip(axes[:, 0], cell.arms)):
        for c, name in enumerate(spec.twist):
            ax.step(t, tw[:, start + c], where="post", label=name, ls="--" if name.endswith("_rad_s") else "-")
        start += len(spec.twist)
        ax.set_ylabel(f"arm {arm} twist")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(run_dir / "twist.png", dpi=110)
    plt.close(fig)


def write_error_plot(run_dir: Path, ticks: list[TickRecord], tolerance_m: float) -> None:
    """error.png: the shape error (truth) vs time with the tolerance."""
    plt = _pyplot()
    t = np.array([r.time_s for r in ticks])
    err = np.array([np.nan if r.shape_error_m is None else r.shape_error_m for r in ticks])
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(t, err * 100, color="tab:blue", label="shape error (truth)")
    ax.axhline(tolerance_m * 100, color="tab:red", ls="--", label="tolerance")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean keypoint error (cm)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(run_dir / "error.png", dpi=110)
    plt.close(fig)


def picture_from_run(run_dir: Path, out: Path, dpi: int = 80) -> Path:
    """A small PNG of a finished run: its task's target beside the achieved shape (truth at the last tick) and the
    initial shape (the README picture of the two-arm cell: top and side views)."""
    plt = _pyplot()
    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    lines = (Path(run_dir) / "ticks.jsonl").read_text().splitlines()
    first, last = json.loads(lines[0]), json.loads(lines[-1])

    task = load_task(summary["task"]).config
    target = task.target
    err = summary["final_shape_error_cm"]
    fig = shape_figure(target, np.asarray(last["truth_keypoints_m"]), np.asarray(first["truth_keypoints_m"]),
                       grippers_m=np.asarray(last["gripper_position_m"]).reshape(-1, 3),
                       title=f"{summary['task']} ({summary['controller']}, seed {summary['seed']}): "
                             f"error {err:.2f} cm at t = {last['time_s']:.1f} s", reel=task.reel)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return Path(out)


if __name__ == "__main__":
    import sys

    print(picture_from_run(Path(sys.argv[1]), Path(sys.argv[2])))
