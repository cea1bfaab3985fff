# Perception (perception/config.py: PerceptionConfig). Lengths in metres, hues on OpenCV's 0-179 scale.
detection:
  # marker beads: saturated red (sim_rig/fiber.py marker_rgba = (1, 0, 0, 1)); red wraps around hue 0
  colour_ranges:
    - {hue_min: 0, hue_max: 10, sat_min: 120, val_min: 60}
    - {hue_min: 170, hue_max: 179, sat_min: 120, val_min: 60}
  min_area_px: 3
  max_area_px: 600
  partial_area_fraction: 0.5
  merge_area_fraction: 1.6
  occluder_margin_m: 0.01         # depth: something >= 1 cm nearer the camera right next to a bead hides part of it
  occluded_weight: 0.5
  pixel_offset_px: [0.0, 0.0]      # sim_rig/camera.py already corrects TinyRenderer's (0, +1) px; [0, 0] on a real camera too
  marker_centre_height_m: 0.0005   # beads are centred on the fiber axis, a fiber radius (0.5 mm) above the table
  lift_threshold_m: 0.005         # a bead the depth image shows > 5 mm above the plane is placed by its depth
  lost_above_m: 0.05              # 2D output: a marker 5 cm above the table -> lost (the fiber left the plane)
  marker_diameter_m: 0.008
tracking:
  n_markers: 13
  gate_m: 0.010
  gate_speed_gain: 0.5
  gate_max_m: 0.03
  gate_growth_m: 0.002
  inner_gate_growth_m: 0.001
  inner_gate_delay_frames: 5
  interior_fill: auto             # memory while the gap's sides move rigidly, else the Hermite curve (perception/tracking.py)
  fill_bend_scale_rad: 0.1        # rig bench, fill-in p95 mm over seeds 0/1/2: (0.05, 0.02) 3.5/6.3/18.3,
  fill_chord_scale: 0.05           # (0.1, 0.05) 3.6/5.0/16.8, (0.2, 0.1) 3.4/3.5/59.7
  end_fill: rigid
  spacing_slack: 0.15
  velocity_gain: 0.8
  hidden_velocity_decay: 0.7
  reorder_margin: 2
  trust_clip: true                 # marker 0 is clamped at the clip: report the clip position
  clip_tolerance_m: 0.02
  max_gap: 4
  min_visible: 6
  max_hidden_frames: 30
  max_unanchored_tail: 1
calibration:
  board: {squares_x: 7, squares_y: 5, square_length_m: 0.06, marker_length_m: 0.045, dictionary: DICT_4X4_50, texture_px_per_square: 96}
  # five placements (one image each) spread over the view of configs/camera.yaml (x -0.70..0.72, y -0.24..0.81 m):
  # near the four image corners, tilted against the pixel grid, and one in the middle (the arm hides part of it).
  # Measured on the rig: 113 corners, 0.37 px RMS, 0.12 mm / 0.016 deg from the rendered pose (see the report).
  placements:
    - {origin_m: [-0.691, 0.683, 0.0002], yaw_rad: 0.25}
    - {origin_m: [0.304, 0.787, 0.0002], yaw_rad: -0.25}
    - {origin_m: [-0.616, 0.177, 0.0002], yaw_rad: -0.25}
    - {origin_m: [0.229, 0.073, 0.0002], yaw_rad: 0.25}
    - {origin_m: [-0.245, 0.366, 0.0002], yaw_rad: 0.3}
  min_corners: 12
  max_reprojection_error_px: 0.5
output_dims: 2
