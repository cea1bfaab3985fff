# Winding onto a reel (controllers/winding.py: WindingConfig): the stages every method's MPC tracks on a reel task.
# Chosen on tune_reel_1p0_three_quarter only (never the reel suite's tasks).
stage_step_rad: 0.349        # 20 deg of wrap per stage
stage_tolerance_m: 0.015     # next stage at a mean keypoint distance below 1.5 cm ...
stage_timeout_s: 3.0         # ... or after 3 s
slack_m: 0.03                # planned shapes 3 cm shorter than the fiber (a taut plan overstretches: the arc stands off)
keepout_margin_m: 0.02       # the gripper stays 2 cm off the reel's surface
speed_max_m_s: 0.03          # slow winding: at the MPC's 0.08 m/s the fiber pulled through the grip (tune task, fkm)
rate_max_rad_s: 0.3
taut_margin_m: 0.003         # stop pulling 3 mm before the slip stop's 10 mm
