"""The rig bench's measurement, written once for every cell (`coiler bench rig`, `coiler bench rig --cell dual`).

A cell's bench scripts its arms' motion (every arm's servo setpoint at each instant) and adds its own figures; the
timing of physics (`command_arms` + `advance`) and of rendering (`capture`, `capture_views`) is this one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def measure(rig, servo_hz: float, commands_at: Callable[[float], list], seconds: float, frames: int) -> dict:
    """The rig bench's measurement, the same on every cell: ``commands_at(t)`` gives every arm's servo setpoint at
    simulated time t (the cell's scripted motion); ``seconds`` of it timed without rendering (`command_arms` +
    `advance`), then ``frames`` frames at 10 Hz along the same motion timed by `capture()` (the overhead camera) and
    `capture_views()` (every camera). Returns the shared figures and, for the cell's own, the truth's ``extra`` after
    the timed motion (``extra_after_motion``) and at each frame (``extra_at_frames``)."""
    dt = 1.0 / servo_hz
    n = int(round(seconds / dt))
    steps0, refused0 = rig.stats["physics_steps"], rig.stats["refused_commands"]
    wall = cpu = 0.0
    for k in range(n):
        cmds = commands_at(k * dt)
        w0, c0 = time.perf_counter(), time.process_time()
        rig.command_arms(cmds)
        rig.advance(dt)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
    steps = rig.stats["physics_steps"] - steps0
    after_motion = dict(rig.truth().extra)
    render, render_cpu, render_views, at_frames = [], [], [], []
    per_frame = int(round(0.1 / dt))
    for k in range(frames):
        for j in range(per_frame):
            rig.command_arms(commands_at((n + k * per_frame + j) * dt))
            rig.advance(dt)
        w0, c0 = time.perf_counter(), time.process_time()
        rig.capture()
        render.append(time.perf_counter() - w0)
        render_cpu.append(time.process_time() - c0)
        w0 = time.perf_counter()
        rig.capture_views()
        render_views.append(time.perf_counter() - w0)
        at_frames.append(dict(rig.truth().extra))
    render_ms = 1e3 * np.array(render)
    return {
        "real_time_factor": round(seconds / wall, 2),
        "real_time_factor_cpu": round(seconds / cpu, 2),
        "physics_step_ms": round(1e3 * wall / max(steps, 1), 4),
        "physics_hz": rig.config.physics_hz,
        "segments": rig.config.fiber_model.segments,
        "render_ms_median": round(float(np.median(render_ms)), 2),
        "render_ms_p95": round(float(np.percentile(render_ms, 95)), 2),
        "render_ms_cpu_median": round(float(np.median(1e3 * np.array(render_cpu))), 2),
        "render_views_ms_median": round(float(np.median(1e3 * np.array(render_views))), 2),
        "resolution_px": [rig.camera_config.width_px, rig.camera_config.height_px],
        "refused_commands": rig.stats["refused_commands"] - refused0,
        "extra_after_motion": after_motion,
        "extra_at_frames": at_frames,
    }
