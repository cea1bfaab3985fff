# The two-arm (3D) cell's colour cameras (perception/multiview_config.py: CameraSetConfig). Each is a Kinect v2
# colour camera (1920x1080, fx = fy = 1081.37 px) cropped to 4:3 and scaled to 640x480 (fx = 480.6 px), as the planar
# cell's camera. The arms face each other along table x (bases near x = -0.75 / +0.75 m); the fiber hangs between
# the grippers over x in [-0.45, 0.45], y in [0.0, 0.6], z in [0, 0.5] m.
# - overhead: 1.35 m above the table centre of the work volume, looking straight down, image-up = table +y;
# - oblique: in front of the cell (y = -0.45 m), 0.75 m up, looking at the middle of the work volume (about 51 deg from
#   the overhead axis: depth resolution for the triangulation).
# The poses here are what the simulator renders from; the sensor uses the poses estimated from the board images.
cameras:
  overhead:
    {width_px: 640, height_px: 480, fx_px: 480.608889, fy_px: 480.608889, cx_px: 319.5, cy_px: 239.5,
     position_m: [0.0, 0.30, 1.35], look_at_m: [0.0, 0.301, 0.0], up: [0.0, 1.0, 0.0], near_m: 0.05, far_m: 4.0}
  oblique:
    {width_px: 640, height_px: 480, fx_px: 480.608889, fy_px: 480.608889, cx_px: 319.5, cy_px: 239.5,
     position_m: [0.0, -0.45, 0.75], look_at_m: [0.0, 0.30, 0.15], up: [0.0, 0.0, 1.0], near_m: 0.05, far_m: 4.0}
calibration:
  # a larger board than the planar cell's (8 cm squares) so the oblique view still decodes its markers;
  # every placement lies where both cameras see it whole
  board: {squares_x: 7, squares_y: 5, square_length_m: 0.08, marker_length_m: 0.06, dictionary: DICT_4X4_50, texture_px_per_square: 96}
  placements:
    - {origin_m: [-0.60, 0.70, 0.0002], yaw_rad: 0.2}
    - {origin_m: [0.12, 0.68, 0.0002], yaw_rad: -0.2}
    - {origin_m: [-0.58, 0.30, 0.0002], yaw_rad: -0.2}
    - {origin_m: [0.12, 0.32, 0.0002], yaw_rad: 0.2}
    - {origin_m: [-0.26, 0.52, 0.0002], yaw_rad: 0.3}
  min_corners: 12
  max_reprojection_error_px: 0.5
