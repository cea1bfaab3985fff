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
