# The two-arm (3D) cell's colour cameras (sim_rig.camera.CameraSetConfig), in render order; `capture()` renders the
# one named overhead (the video), `capture_views()` all of them. Each is a Kinect v2 colour camera (1920x1080,
# fx = fy = 1081.37 px) cropped to 4:3 and scaled to 640x480 (fx = 480.6 px), as the planar cell's camera. The arms
# face each other along table x (bases at x = -0.60 / +0.60 m, y = 0.30, configs/robot_dual.yaml); the fiber hangs
# between the grippers (x in [-0.2, 0.2] at reset, 0.40 m above the table).
# - overhead: 1.35 m above the table centre of the work volume, looking straight down, image-up = table +y;
# - oblique: in front of the cell (y = -0.45 m), 0.75 m up, looking at the middle of the work volume (about 57 deg from
#   the overhead axis: depth resolution for the triangulation).
# The poses and intrinsics here are what the simulator renders with; the sensor uses the ones estimated from the
# calibration board images (configs/perception_dual.yaml: calibration).
cameras:
  overhead:
    {width_px: 640, height_px: 480, fx_px: 480.608889, fy_px: 480.608889, cx_px: 319.5, cy_px: 239.5,
     position_m: [0.0, 0.30, 1.35], look_at_m: [0.0, 0.301, 0.0], up: [0.0, 1.0, 0.0], near_m: 0.05, far_m: 4.0}
  oblique:
    {width_px: 640, height_px: 480, fx_px: 480.608889, fy_px: 480.608889, cx_px: 319.5, cy_px: 239.5,
     position_m: [0.0, -0.45, 0.75], look_at_m: [0.0, 0.30, 0.27], up: [0.0, 0.0, 1.0], near_m: 0.05, far_m: 4.0}
