"""`coiler calibrate`: estimate the overhead camera's pose from ChArUco board images and write the calibration file.

On the simulated cell the board is laid on the table at each of the configured placements
(configs/perception.yaml `calibration.placements`) in the rig's PyBullet world, the rig's camera takes one image
per placement, and `perception.calibration.estimate_camera_pose` solves the pose (intrinsics from the camera
config). The result goes to ``--out`` (JSON, default runs/calibration.json), which the loop loads. A board that
is not found or a reprojection error above the limit is a one-line error (exit 2). Because this is a
simulation, the figures also compare the estimate with the pose the rig renders from (`sim_*` keys) — the loop
itself never reads that pose.

``--cell dual``: every camera of the two-arm cell (configs/cameras_dual.yaml) is calibrated — intrinsics and pose
together — from board images at the tilted placements of configs/perception_dual.yaml, rendered in the cleared
`DualArmRig` (`coiler.rig_calibration.calibrate_dual_rig`); the results replace the cached ones the loop and the
bench use (``$COILER_CACHE/calibration/``). Figures per camera: ``<name>_reprojection_rms_px``, ``<name>_n_corners``,
``<name>_sim_centre_error_mm`` / ``_sim_rotation_error_deg`` (against the rendered pose) and ``<name>_sim_f*_error_px``
/ ``_sim_c*_error_px`` (estimated minus rendered intrinsics), and ``sim_work_volume_reprojection_max_px`` — how far the
estimated cameras put points of the work volume from where the rendered ones do (the error that matters for 3D).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import cv2
import numpy as np

from coiler.core.checks import check_writable_dir, check_writable_file, in_file, out_dir, out_file, seed
from coiler.core.config import load, load_named
from coiler.core.errors import UsageError
from coiler.core.schemas import CameraConfig, FiberConfig
from coiler.rig_calibration import calibrate_dual_rig, calibrate_rig, dual_calibration_cache_path, intrinsics_error, pose_error, write_calibration_atomic
from perception.calibration import save_calibration
from perception.camera_model import CameraPose, Intrinsics, PinholeCamera
from perception.config import load_perception_config
from perception.multiview_config import load_multiview_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cell", choices=("planar", "dual"), default="planar",
                        help="planar: the one-arm cell's overhead camera (default); dual: every camera of the two-arm cell")
    parser.add_argument("--out", type=out_file(".json"), default=None,
                        help="planar: calibration file to write (default runs/calibration.json); dual: not used (the cache is written)")
    parser.add_argument("--fiber", default="fiber_0p6", help="fiber config name or YAML path of the rig (default fiber_0p6)")
    parser.add_argument("--camera", type=in_file, default=None,
                        help="camera config YAML (default configs/camera.yaml; --cell dual: camera set, default configs/cameras_dual.yaml)")
    parser.add_argument("--perception", type=in_file, default=None,
                        help="perception config YAML (default configs/perception.yaml; --cell dual: configs/perception_dual.yaml)")
    parser.add_argument("--seed", type=seed, default=0, help="rig reset seed (default 0)")
    parser.add_argument("--save-images", type=out_dir, default=None, metavar="DIR", help="also write the board images as PNG to DIR")


def run(args: argparse.Namespace) -> dict:
    if args.cell == "dual":
        return _run_dual(args)
    if args.out is None:
        args.out = check_writable_file("runs/calibration.json", "calibration file (default --out)")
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


def _run_dual(args: argparse.Namespace) -> dict:
    from sim_rig.camera import load_camera_set

    if args.out is not None:
        raise UsageError("--out: not used with --cell dual (each camera's calibration goes to the cache, $COILER_CACHE/calibration/)")
    cfg = load_multiview_config(args.perception)
    cameras = load_camera_set(args.camera)
    check_writable_dir(dual_calibration_cache_path(next(iter(cameras.cameras.values())), cfg).parent,
                       "calibration cache folder ($COILER_CACHE)")
    fiber = load_named(FiberConfig, "fibers", args.fiber)
    from sim_rig.dual import DualArmRig  # after the config checks: importing pybullet prints a banner

    with DualArmRig.from_names(fiber, camera_config=cameras) as rig:
        rig.reset(args.seed)
        results, images = calibrate_dual_rig(rig, cfg)
        names = rig.camera_names
    out: dict = {"cell": "dual", "cameras": list(names), "n_images_per_camera": len(cfg.calibration.placements),
                 "intrinsics": cfg.calibration.intrinsics}
    grid = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 7), np.linspace(0.15, 0.45, 4), np.linspace(0.1, 0.5, 5)), -1).reshape(-1, 3)
    worst = 0.0
    for name, result in zip(names, results):
        cam = cameras.cameras[name]
        path = dual_calibration_cache_path(cam, cfg)
        write_calibration_atomic(path, result, "coiler calibrate --cell dual")
        centre_mm, angle_deg = pose_error(result, cam)
        rendered = PinholeCamera(Intrinsics.from_camera_config(cam), CameraPose.from_look_at(cam.position_m, cam.look_at_m, cam.up))
        estimated = PinholeCamera(result.intrinsics, result.pose)
        worst = max(worst, float(np.max(np.linalg.norm(estimated.project(grid) - rendered.project(grid), axis=1))))
        out.update({
            f"{name}_calibration_file": str(path),
            f"{name}_n_corners": result.n_corners,
            f"{name}_reprojection_rms_px": round(result.reprojection_rms_px, 4),
            f"{name}_sim_centre_error_mm": round(centre_mm, 3),
            f"{name}_sim_rotation_error_deg": round(angle_deg, 4),
            **{f"{name}_sim_{k.replace('_px', '')}_error_px": round(v, 3) for k, v in intrinsics_error(result, cam).items()},
        })
        print(f"{name}: {result.reprojection_rms_px:.3f} px over {result.n_corners} corners -> {path}", file=sys.stderr)
    out["sim_work_volume_reprojection_max_px"] = round(worst, 3)
    if args.save_images:
        folder = Path(args.save_images)
        folder.mkdir(parents=True, exist_ok=True)
        for name, imgs in zip(names, images):
            for i, rgb in enumerate(imgs):
                cv2.imwrite(str(folder / f"board_{name}_{i}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return out
