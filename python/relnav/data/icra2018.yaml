# relnav's one engine configuration for the ICRA 2018 flight logs
# (shared/data/icra2018, imported with `relnav import icra2018`). Every log
# gets these settings; per log only the manifest's facts differ (responder
# set, attitude convention, window) and, in `relnav reproduce`, the
# leave-one-out calibration (range offsets, target_height).
#
# The logs carry no raw IMU: the kinematic model (constant velocity, white
# acceleration) with the onboard attitude as an external-attitude stream
# and an online yaw offset. Values chosen by a grid search over these five
# logs with leave-one-out calibration, maximising the worst ratio to the
# onboard estimator (see the report of `relnav reproduce`).
motion_model: kinematic
noise:
  uwb_range: 0.03            # m; ranges scatter 0.02-0.04 m about motion capture
  rangefinder: 0.03          # m
  attitude_roll_pitch: 0.01  # rad; onboard roll/pitch scatter 0.004-0.02 rad
  attitude_yaw: 0.03         # rad
  kinematic_accel: 0.1       # m/s^2/sqrt(Hz); slow flights (0.2-0.5 m/s)
  kinematic_attitude: 0.02   # rad/sqrt(s)
  yaw_offset_rw: 0.02        # rad/sqrt(s); the onboard yaw offset drifts
filter:
  gate: {uwb: 0.999, rangefinder: 0.999, attitude: 0.9999, flow: 0.999}
