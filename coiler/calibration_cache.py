"""Camera calibration for headless trials: estimate the camera pose on the simulated cell, once per camera set-up.

As on a real cell, the pose is estimated from images of a ChArUco board laid on the table (never read from the
simulator). The result is cached under ``<runs_root>/calibration/<hash>.json``, the hash covering the camera config and
the calibration settings, so a changed camera is recalibrated. The rig must be reset again after calibrating.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path


def ensure_calibration(rig, runs_root: Path) -> Path:
    """Path of a calibration file valid for this rig's camera; calibrates (and caches) when there is none."""
    from coiler.commands.calibrate import calibrate_rig
    from perception.calibration import save_calibration
    from perception.config import load_perception_config

    cfg = load_perception_config(None)
    key = json.dumps([rig.camera_config.model_dump(mode="json"), cfg.calibration.model_dump(mode="json")], sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:12]
    path = Path(runs_root) / "calibration" / f"camera_{digest}.json"
    if not path.is_file():
        print(f"calibrating the camera from ChArUco board images -> {path}", file=sys.stderr)
        rig.reset(0)
        result, _ = calibrate_rig(rig, cfg)
        save_calibration(path, result, command="coiler run (automatic calibration)")
        print(f"  reprojection error {result.reprojection_rms_px:.3f} px over {result.n_corners} corners", file=sys.stderr)
    return path
