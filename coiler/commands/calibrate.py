"""`coiler calibrate`: estimate the overhead camera's pose from ChArUco board images and write the calibration file.

On the simulated cell the board is laid on the table at each of the configured placements
(configs/perception.yaml `calibration.placements`) in the rig's PyBullet world, the rig's camera takes one image
per placement, and `perception.calibration.estimate_camera_pose` solves the pose (intrinsics from the camera
config). The result goes to ``--out`` (JSON, default runs/calibration.json), which the loop loads. A board that
is not found or a reprojection error above the limit is a one-line error (exit 2). Because this is a
simulation, the figures also compare the estimate with the pose the rig renders from (`sim_*` keys) — the loop
itself never reads that pose.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from coiler.core.checks import in_file, out_dir, out_file, seed
from coiler.rig_calibration import calibrate_rig, pose_error
from perception.calibration import save_calibration
from perception.config import load_perception_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=out_file(".json"), default="runs/calibration.json", help="calibration file to write (default runs/calibration.json)")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber config name or YAML path of the rig (default fiber_0p6)")
    parser.add_argument("--camera", type=in_file, default=None, help="camera config YAML (default configs/camera.yaml)")
    parser.add_argument("--perception", type=in_file, default=None, help="perception config YAML (default configs/perception.yaml)")
    parser.add_argument("--seed", type=seed, default=0, help="rig reset seed (default 0)")
    parser.add_argument("--save-images", type=out_dir, default=None, metavar="DIR", help="also write the board images as PNG to DIR")


def run(args: argparse.Namespace) -> dict:
    from coiler.core.config import load, load_named
    from coiler.core.schemas import CameraConfig, FiberConfig

    cfg = load_perception_config(args.perception)
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    camera = load(CameraConfig, args.camera) if args.camera is not None else None
    from sim_rig.rig import SimRig  # after the config checks: importing pybullet prints a banner

    rig = SimRig.from_names(fiber, camera_config=camera)
    try:
        rig.reset(args.seed)
        result, images = calibrate_rig(rig, cfg)
        camera_config = rig.camera_config
    finally:
        rig.close()
    if args.save_images:
        import cv2

        folder = Path(args.save_images)
        folder.mkdir(parents=True, exist_ok=True)
        for i, rgb in enumerate(images):
            cv2.imwrite(str(folder / f"board_{i}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    command = "coiler " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv and sys.argv[0].endswith("coiler") else "coiler calibrate"
    path = save_calibration(args.out, result, command=command)
    centre_mm, angle_deg = pose_error(result, camera_config)
    print(f"calibration written to {path}", file=sys.stderr)
    return {
        "calibration_file": str(path),
        "n_images": len(images),
        "n_corners": result.n_corners,
        "reprojection_rms_px": round(result.reprojection_rms_px, 4),
        "camera_centre_m": [round(v, 5) for v in result.pose.centre_m.tolist()],
        "sim_centre_error_mm": round(centre_mm, 3),
        "sim_rotation_error_deg": round(angle_deg, 4),
    }
