"""The plot of a batch table: success rate and task error per controller, one group of bars per task."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from coiler.cache import atomic_write_bytes


def plot_table(result: dict, path: Path) -> Path:
    """Write ``path`` (PNG): left, successes / trials per controller; right, the mean task error (cm) over all trials
    with the mean over the successful ones as a marker. An empty table gives a figure saying so."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = result["table"]
    tasks = list(table)
    controllers = list(dict.fromkeys(c for rows in table.values() for c in rows))
    fig, (ax_s, ax_e) = plt.subplots(1, 2, figsize=(11, 4.2))
    if not tasks:
        for ax in (ax_s, ax_e):
            ax.text(0.5, 0.5, "no finished trials", ha="center", va="center", transform=ax.transAxes)
    width = 0.8 / max(len(controllers), 1)
    x = np.arange(len(tasks))
    for j, ctrl in enumerate(controllers):
        rows = [table[t].get(ctrl) for t in tasks]
        pos = x - 0.4 + (j + 0.5) * width
        rate = [np.nan if r is None else r["successes"] / r["trials"] for r in rows]
        err = [np.nan if r is None or r["task_error_cm_mean"] is None else r["task_error_cm_mean"] for r in rows]
        err_ok = [np.nan if r is None or r["task_error_cm_mean_success"] is None else r["task_error_cm_mean_success"] for r in rows]
        ax_s.bar(pos, rate, width, label=ctrl)
        ax_e.bar(pos, err, width, label=ctrl)
        ax_e.plot(pos, err_ok, "k_", markersize=10)
    for ax in (ax_s, ax_e):
        ax.set_xticks(x, tasks)
        ax.grid(axis="y", alpha=0.3)
    ax_s.set_ylim(0, 1.05)
    ax_s.set_ylabel("success rate")
    ax_e.set_ylabel("task error, cm (bar: all trials, tick: successful)")
    if any(v > 0 for rows in table.values() for r in rows.values() for v in [r["task_error_cm_mean"] or 0]):
        ax_e.set_yscale("log")
    if controllers:
        ax_s.legend(fontsize=8, loc="lower left")
    fig.suptitle(f"{result['trials_finished']} of {result['trials_planned']} trials finished")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
