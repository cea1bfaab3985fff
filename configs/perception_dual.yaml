# The two-camera cell's marker sensor (perception/multiview_config.py: MultiViewConfig). Lengths in metres.
detection:
  # the same red beads as the planar cell (configs/perception.yaml); colour only: the cameras give no depth
  colour_ranges:
    - {hue_min: 0, hue_max: 10, sat_min: 120, val_min: 60}
    - {hue_min: 170, hue_max: 179, sat_min: 120, val_min: 60}
  min_area_px: 2
  max_area_px: 600
  partial_area_fraction: 0.4      # TinyRenderer draws a 2-px-radius bead smaller than its disc (measured 0.65-0.9 of pi r^2)
  merge_area_fraction: 1.6
  pixel_offset_px: [0.0, 0.0]      # sim_rig/camera.py corrects TinyRenderer's (0, +1) px; [0, 0] on a real camera too
  marker_diameter_m: 0.008
calibration:
  # every camera of configs/cameras_dual.yaml images the board at each pose below (the cleared cell: no fiber, arms
  # parked). The board stands at known poses in the work volume (a fixture's locating pins), tilted toward both cameras
  # (3-44 deg from each view axis); all corners together are one 3D target, which fixes each camera's intrinsics and
  # pose together (perception.calibration.estimate_camera). Every pose is seen whole by both cameras (checked by
  # projecting the board's outline).
  board: {squares_x: 7, squares_y: 5, square_length_m: 0.06, marker_length_m: 0.045, dictionary: DICT_4X4_50, texture_px_per_square: 96}
  placements:
    - {origin_m: [-0.3749, 0.3851, 0.2533], yaw_rad: 0.0, roll_rad: 0.45, pitch_rad: 0.35}
    - {origin_m: [-0.0196, 0.3851, 0.1093], yaw_rad: 0.0, roll_rad: 0.45, pitch_rad: -0.35}
    - {origin_m: [-0.2353, 0.5536, 0.0724], yaw_rad: 0.2, roll_rad: 0.15, pitch_rad: 0.0}
    - {origin_m: [-0.3167, 0.5217, 0.3766], yaw_rad: -0.3, roll_rad: 0.7, pitch_rad: 0.0}
    - {origin_m: [-0.0622, 0.4045, 0.4164], yaw_rad: 0.3, roll_rad: 0.7, pitch_rad: 0.2}
    - {origin_m: [-0.21, 0.3433, 0.2443], yaw_rad: 0.0, roll_rad: 0.3, pitch_rad: 0.0}
    - {origin_m: [-0.21, 0.4316, 0.4719], yaw_rad: 0.0, roll_rad: 0.5, pitch_rad: 0.0}
    - {origin_m: [-0.0515, 0.5515, 0.0734], yaw_rad: 0.4, roll_rad: 0.25, pitch_rad: -0.3}
  min_corners: 12
  max_reprojection_error_px: 0.5
  intrinsics: estimate
  max_focal_error_fraction: 0.05
triangulation:
  refine_iterations: 3
  max_reprojection_error_px: 2.0
  min_ray_angle_deg: 3.0
work_centre_m: [0.0, 0.3, 0.3]     # middle of the work volume: each view's expected bead area
tracking:
  n_markers: 13
  gate_m: 0.012
  gate_speed_gain: 0.5
  gate_growth_m: 0.002
  gate_max_m: 0.04
  spacing_slack: 0.15
  velocity_gain: 0.8
  hidden_velocity_decay: 0.7
  single_view_confidence: 0.3
  anchor_tolerance_m: 0.03
  max_gap: 4
  min_visible: 6
  max_lost_frames: 10
  reorder_margin: 2
  ordering: global               # one chain between both grippers (dynamic programme); grown: from each end, must agree
