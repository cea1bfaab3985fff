"""`RerunTickLogger`: a tick observer that records a trial on one Rerun timeline into ``run.rrd`` (``coiler run --rerun``).

Optional: needs the ``viz`` extra (``pip install -e '.[viz]'``, rerun-sdk); without it, building the logger is a one-line
`DataError` naming the extra. Open the file with ``coiler view RUN_DIR`` (or ``rerun RUN_DIR/run.rrd``).
Cost (measured, case1 5 s, 2-core machine under load): 20-55 ms of wall time per tick (one more camera render and a
JPEG), outside the loop's measured compute, like ``--video``; with ``--realtime`` that can cause overruns. About 25 kB per
tick on disk (JPEG quality 85). Lockstep results are unchanged (same ticks.jsonl with and without it).

Timelines: ``tick`` (sequence k) and ``sim_time`` (the tick's time, s). Entities (SI units, table frame unless stated):

| entity | archetype | content |
|---|---|---|
| ``camera/image`` | EncodedImage (JPEG) | the overhead camera frame at the tick |
| ``camera/image/keypoints/{perceived,true,target}`` | Points2D | the keypoints projected into the image (pixels) |
| ``table/keypoints/{perceived,true}`` | Points3D | perceived (colour: confidence) and true keypoints (planar: z = 0) |
| ``table/keypoints/target`` | Points3D, static | the target shape |
| ``table/gripper`` | Transform3D | TCP pose commanded at the end of the tick (kinematics of the last joint command) |
| ``table/gripper_measured`` | Points3D | TCP position at the tick's start (joint state + kinematics), what the controller saw |
| ``table/twist`` | Arrows3D | the commanded linear TCP velocity at the gripper, 1 m/s drawn as 1 m |
| ``twist/<name>`` | Scalars | the commanded twist per input (vx_m_s, vy_m_s, wz_rad_s for planar cells) |
| ``metrics/shape_error_cm``, ``metrics/e_p_cm2`` | Scalars | against the ground truth (evaluation only) |
| ``status/controller``, ``status/sensor``, ``status/events`` | TextLog | per-tick statuses (WARN when not ok), events |
| ``controller/<key>`` | TextLog / Scalars | the controller's diagnostics (MPC: ``mpc_status``, ``iterations``, ``cost``) |
| ``timings/<stage>_ms`` | Scalars | every stage timing of the tick and ``compute`` |
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from coiler.core.errors import DataError
from coiler.loop import TickRecord

RRD_NAME = "run.rrd"
PLANAR_TWIST = ("vx_m_s", "vy_m_s", "wz_rad_s")
SPATIAL_TWIST = ("vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s")


def import_rerun():
    """The rerun module, or a one-line `DataError` saying how to install it."""
    try:
        import rerun
    except ImportError:
        raise DataError("Rerun recording needs rerun-sdk: pip install -e '.[viz]'") from None
    return rerun


def _lift(p: np.ndarray) -> np.ndarray:
    """(N, 2) planar points -> (N, 3) with z = 0; (N, 3) unchanged."""
    p = np.asarray(p, float)
    return p if p.shape[1] == 3 else np.hstack([p, np.zeros((len(p), 1))])


class RerunTickLogger:
    """Call once per tick with the tick's record and camera frame; `close` at the end (writes the file's footer).

    project: (N, 3) table-frame points -> (N, 2) pixels (the camera model), or None for no 2D overlays;
    gripper_pose: joint positions (6,) rad -> (TCP position (3,) m, yaw rad), or None for no gripper pose.
    """

    def __init__(self, path: Path | str, target_m: np.ndarray, project: Callable[[np.ndarray], np.ndarray] | None = None,
                 gripper_pose: Callable[[np.ndarray], tuple[np.ndarray, float]] | None = None,
                 application_id: str = "coiler", recording_name: str = "") -> None:
        rr = import_rerun()
        self._rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.target_m = np.asarray(target_m, float)
        self._project = project
        self._gripper_pose = gripper_pose
        self.ticks = 0
        self._rec = rr.RecordingStream(application_id)
        self._rec.save(str(self.path))
        if recording_name:
            self._rec.send_recording_name(recording_name)
        self._rec.log("table", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._rec.log("table/keypoints/target", rr.Points3D(_lift(self.target_m), colors=[220, 40, 40], radii=0.004), static=True)

    def __call__(self, rec: TickRecord, rgb: np.ndarray | None = None) -> None:
        rr, log = self._rr, self._rec.log
        self._rec.set_time("tick", sequence=int(rec.k))
        self._rec.set_time("sim_time", duration=float(rec.time_s))
        perceived = _lift(rec.keypoints_m)
        conf = np.clip(np.asarray(rec.confidence, float), 0.0, 1.0)
        colors = np.stack([255 * (1 - conf), 200 * np.ones_like(conf), 40 * np.ones_like(conf)], axis=1).astype(np.uint8)
        log("table/keypoints/perceived", rr.Points3D(perceived, colors=colors, radii=0.004))
        truth = None if rec.truth_keypoints_m is None else _lift(rec.truth_keypoints_m)
        if truth is not None:
            log("table/keypoints/true", rr.Points3D(truth, colors=[40, 120, 255], radii=0.003))
        if rgb is not None:
            log("camera/image", rr.Image(np.ascontiguousarray(np.asarray(rgb)[..., :3])).compress(jpeg_quality=85))
            if self._project is not None:
                for name, pts, colour in (("perceived", perceived, [40, 200, 40]), ("true", truth, [40, 120, 255]),
                                          ("target", _lift(self.target_m), [220, 40, 40])):
                    if pts is not None:
                        log(f"camera/image/keypoints/{name}", rr.Points2D(self._project(pts), colors=colour, radii=3.0))
        twist = np.asarray(rec.twist, float)
        names = PLANAR_TWIST if twist.size == 3 else SPATIAL_TWIST if twist.size == 6 else tuple(f"u{i}" for i in range(twist.size))
        for name, value in zip(names, twist):
            log(f"twist/{name}", rr.Scalars(float(value)))
        g_meas = np.asarray(rec.gripper_position_m, float)
        log("table/gripper_measured", rr.Points3D([g_meas], colors=[255, 255, 255], radii=0.005))
        lin = np.zeros(3)
        lin[: 2 if twist.size == 3 else 3] = twist[: 2 if twist.size == 3 else 3]
        log("table/twist", rr.Arrows3D(origins=[g_meas], vectors=[lin], colors=[255, 160, 0]))
        if self._gripper_pose is not None:
            pos, yaw = self._gripper_pose(np.asarray(rec.joint_positions_rad, float))
            log("table/gripper", rr.Transform3D(translation=np.asarray(pos, float),
                                                rotation=rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(yaw))))
        if rec.shape_error_m is not None:
            log("metrics/shape_error_cm", rr.Scalars(100.0 * rec.shape_error_m))
        if rec.e_p_m2 is not None:
            log("metrics/e_p_cm2", rr.Scalars(1e4 * rec.e_p_m2))
        log("status/controller", rr.TextLog(rec.controller_status, level="INFO" if rec.controller_status == "ok" else "WARN"))
        log("status/sensor", rr.TextLog(rec.sensor_status, level="INFO" if rec.sensor_status == "ok" else "WARN"))
        if rec.events:
            log("status/events", rr.TextLog(", ".join(rec.events), level="WARN"))
        for key, value in rec.controller_info.items():  # e.g. the MPC's mpc_status, iterations, cost
            if isinstance(value, str):
                log(f"controller/{key}", rr.TextLog(value))
            elif isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
                log(f"controller/{key}", rr.Scalars(float(value)))
        for stage, ms in {**rec.timings_ms, "compute": rec.compute_ms}.items():
            log(f"timings/{stage.removesuffix('_ms')}_ms", rr.Scalars(float(ms)))
        self.ticks += 1

    def close(self) -> Path:
        """Flush and finish the file; returns its path."""
        self._rec.flush()
        self._rec.disconnect()
        return self.path


def read_recording(path: Path | str) -> dict[str, list[int]]:
    """Entity path -> sorted ``tick`` values it was logged at (static entities: []), read back with the Rerun SDK."""
    rr = import_rerun()  # noqa: F841 — the same one-line error when the SDK is missing
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no Rerun recording here")
    try:
        reader = RrdReader(path)
        out: dict[str, set[int]] = {}
        for chunk in reader.stream():
            ticks = out.setdefault(chunk.entity_path, set())
            if not chunk.is_static and "tick" in chunk.timeline_names:
                ticks.update(int(t) for t in chunk.to_record_batch().column("tick").to_pylist())
    except (OSError, ValueError, RuntimeError) as err:
        raise DataError(f"{path}: not a readable Rerun recording ({type(err).__name__})") from None
    return {entity: sorted(ticks) for entity, ticks in out.items() if not entity.startswith("/__")}
