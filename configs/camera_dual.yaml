# Overhead camera of the two-arm cell (coiler.core.schemas.CameraConfig): the planar cell's intrinsics (Kinect v2
# colour cropped to 4:3, scaled to 640x480), 1.30 m above the table over the span's midpoint, image-up = table +y:
# sees about x in [-0.87, 0.87], y in [-0.35, 0.95] m on the table, both grippers and the hanging fiber.
width_px: 640
height_px: 480
fx_px: 480.608889
fy_px: 480.608889
cx_px: 319.5
cy_px: 239.5
position_m: [0.0, 0.29, 1.30]
look_at_m: [0.0, 0.30, 0.0]
up: [0.0, 1.0, 0.0]
near_m: 0.05
far_m: 3.0
