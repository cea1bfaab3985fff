"""Perception: camera frames → the fiber's 13 ordered, tracked keypoints in the table frame.

Modules, each with one job:
- `camera_model`: pinhole intrinsics/extrinsics, projection, back-projection onto a plane z = const;
- `calibration`: ChArUco board detection, camera pose by solvePnP (and intrinsics + pose together from posed boards),
  the calibration file (read/write);
- `detection`: HSV segmentation of the marker beads, sub-pixel centroids, touching-bead split, partial-occlusion flag;
- `chain_growth`: ordering markers by growing a chain from a known end (used by both trackers);
- `tracking`: ordering from the clip, identity by assignment + arc-length checks, fill-in of hidden markers, status;
- `sensor`: `MarkerSensor`, the `coiler.core.interfaces.KeypointSensor` the loop steps;
- `config`: `PerceptionConfig` (configs/perception.yaml);
- two cameras, 3D keypoints (the two-arm cell): `multiview` (`MultiViewMarkerSensor`), `triangulation` (DLT + refinement),
  `tracking3d` (the marker chain between two grippers), `multiview_config` (configs/perception_dual.yaml; the cameras: configs/cameras_dual.yaml, `sim_rig.camera`).

Nothing here imports pybullet or sim_rig: the simulated board lives in `coiler.sim_board` (it joins the rig and perception's board, so it sits above both).
"""
