# Fixed overhead camera (coiler.core.schemas.CameraConfig). Intrinsics: a Kinect v2 colour camera (1920x1080,
# fx = fy = 1081.37 px, cx = 959.5, cy = 539.5) cropped to 4:3 (central 1440x1080) and scaled by 4/9 to 640x480
# (sim_rig.camera.kinect_v2_intrinsics; tests/test_camera.py checks these numbers against it). OpenCV pixel
# convention (pixel centres at integer coordinates); the rig's renderer is corrected to obey it exactly.
# Pose: 1.05 m above the table, slightly off-nadir, image-up = table +y; sees x in [-0.70, 0.72], y in [-0.24, 0.81] m
# on the table (2.2 mm/px): the 0.6 m fiber's whole half-disk workspace and most of the 1.0 m fiber's reachable one.
# With the UR5 on the far side (configs/robot.yaml) the arm leans out of the image: over the 21 reachable of 27
# gripper poses (0.3/0.45/0.6 m from the clip, 9 headings) with a straight fiber from the clip, 0 of 273 markers were
# hidden by the arm (measured); it hides markers when the gripper works beyond the fiber (tests/test_rig.py).
width_px: 640
height_px: 480
fx_px: 480.608889
fy_px: 480.608889
cx_px: 319.5
cy_px: 239.5
position_m: [0.01, 0.28, 1.05]
look_at_m: [0.0, 0.29, 0.0]
up: [0.0, 1.0, 0.0]
near_m: 0.05
far_m: 3.0
