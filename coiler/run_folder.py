"""A trial's run folder: summary.json, ticks.jsonl (one JSON object per tick), plots (PNG) and optionally video.mp4.

Layout::

    runs/<UTC time>_<task>_<controller>_s<seed>/
        summary.json     result, metrics, timing percentiles, config provenance; written atomically (temp file + rename),
                         also for a run ended by an exception or an interrupt (reason "interrupted")
        ticks.jsonl      per tick: time, keypoints + confidence, truth, errors, twist, joint command, timings, statuses, events;
                         a line per tick, written and flushed as the run goes
        shape.png        target vs achieved shape (truth) and the initial shape (3D keypoints: top x-y and side x-z views)
        error.png        shape error vs time with the tolerance
        twist.png        commanded twist vs time, one panel per arm (the plots: `coiler.plots`)
        video.mp4        (--video) the camera with detected keypoints (green, confidence-shaded) and the target (red)
        traceback.txt    (a batch trial that crashed) the exception's traceback, or which signal ended its worker

A batch (`coiler trials`) names its trials' folders ``<batch>/runs/<task>_<controller>_s<seed>`` (``_2``, ``_3``, ...
for a later attempt of the same trial), chosen before the trial starts (`batch_run_dir`).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
from pathlib import Path

import cv2
import numpy as np

from coiler.loop import TickRecord
from coiler.report import to_json


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def make_run_dir(root: Path, task: str, controller: str, seed: int) -> Path:
    """Create a fresh, uniquely named run folder under ``root`` (characters other than letters, digits, ``_.-`` in the
    task and controller names, e.g. the ``:`` of a plug-in ``package.module:Factory``, become ``_``)."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    base = root / f"{stamp}_{_safe(task)}_{_safe(controller)}_s{seed}"
    path, i = base, 1
    while path.exists():
        path = Path(f"{base}_{i}")
        i += 1
    path.mkdir(parents=True)
    return path


def batch_run_dir(root: Path, task: str, controller: str, seed: int, taken: set[Path] = frozenset()) -> Path:
    """The folder a batch trial will write (not created): ``root/<task>_<controller>_s<seed>``, or with the first suffix
    ``_2``, ``_3``, ... that neither exists nor is in ``taken``."""
    base = root / f"{_safe(task)}_{_safe(controller)}_s{seed}"
    path, i = base, 2
    while path.exists() or path in taken:
        path = Path(f"{base}_{i}")
        i += 1
    return path


def tick_to_dict(rec: TickRecord) -> dict:
    return {
        "k": rec.k,
        "time_s": rec.time_s,
        "keypoints_m": rec.keypoints_m,
        "confidence": rec.confidence,
        "sensor_status": rec.sensor_status,
        "truth_keypoints_m": rec.truth_keypoints_m,
        "shape_error_m": rec.shape_error_m,
        "e_p_m2": rec.e_p_m2,
        "twist": rec.twist,
        "controller_status": rec.controller_status,
        "controller_info": rec.controller_info,
        "motion_status": rec.motion_status,
        "joint_command_positions_rad": rec.joint_positions_rad,
        "joint_command_velocities_rad_s": rec.joint_velocities_rad_s,
        "gripper_position_m": rec.gripper_position_m,
        "timings_ms": rec.timings_ms,
        "compute_ms": rec.compute_ms,
        "missed_deadlines": rec.missed_deadlines,
        "events": rec.events,
    }


class TickLog:
    """ticks.jsonl written as the run goes: one JSON line per tick, flushed, so an interrupted run keeps its ticks."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = path.open("w", encoding="utf-8")

    def write(self, rec: TickRecord) -> None:
        self._fh.write(to_json(tick_to_dict(rec)) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def write_ticks(path: Path, ticks: list[TickRecord]) -> None:
    log = TickLog(path)
    try:
        for rec in ticks:
            log.write(rec)
    finally:
        log.close()


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temp file in the same folder and `os.replace`: readers see the old file or the
    whole new one, never a part, whatever interrupts the writer."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_summary(path: Path, summary: dict) -> None:
    write_atomic(path, json.dumps(json.loads(to_json(summary)), indent=2) + "\n")


class VideoWriter:
    """MP4 of annotated camera frames (imageio + ffmpeg); draws detected keypoints and the target projected into the image."""

    def __init__(self, path: Path, fps: float, project) -> None:
        import imageio.v2 as imageio

        self._writer = imageio.get_writer(str(path), fps=fps, codec="libx264", quality=7, macro_block_size=8)
        self._project = project  # (N, 3) table-frame points -> (N, 2) pixels

    def add(self, rgb: np.ndarray, keypoints_m: np.ndarray, confidence: np.ndarray, target_m: np.ndarray, text: str) -> None:
        img = np.ascontiguousarray(rgb[..., :3].copy())
        d = target_m.shape[1]

        def lift(p: np.ndarray) -> np.ndarray:
            return p if d == 3 else np.hstack([p, np.zeros((len(p), 1))])

        for (u, v) in self._project(lift(target_m)):
            cv2.circle(img, (int(round(u)), int(round(v))), 5, (255, 0, 0), 1, cv2.LINE_AA)
        for (u, v), c in zip(self._project(lift(keypoints_m[:, :d])), confidence):
            colour = (0, 200, 0) if c > 0.5 else (255, 200, 0)
            cv2.drawMarker(img, (int(round(u)), int(round(v))), colour, cv2.MARKER_CROSS, 8, 1, cv2.LINE_AA)
        cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        self._writer.append_data(img)

    def close(self) -> None:
        self._writer.close()
