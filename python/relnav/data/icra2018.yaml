# relnav's one engine configuration for the ICRA 2018 flight logs
# (shared/data/icra2018, imported with `relnav import icra2018`). Every log
# gets these settings; per log only the manifest's facts differ (responder
# set, attitude convention, window) and, in `relnav reproduce`, the
# leave-one-out calibration (range offsets, target_height).
#
# The logs carry no raw IMU: the kinematic model (constant velocity, white
# acceleration) with the onboard attitude as an external-attitude stream
# and an online yaw offset.
#
# The range noise and the kinematic acceleration are the error model fitted
# to these flights' ranges and motion capture, each log with its
# leave-one-out calibration (`relnav reproduce` prints the fit in its
# report; `relnav calibrate --error-model` fits other logs): 2 cm white,
# 2.85 cm correlated per antenna pair over ~7 s (multipath, the antenna
# pattern, the calibration's own error), which the filter holds as
# Gauss-Markov consider states. The target's velocity is always estimated:
# a static target costs nothing where there is no flow, and a moving one
# needs no switch. The other values were chosen by a grid search over these
# five logs (maximising the worst ratio to the onboard estimator).
motion_model: kinematic
noise:
  uwb_range: 0.0197               # m, white part
  uwb_range_correlated: 0.0285    # m, per pair, first-order Gauss-Markov
  uwb_range_correlation_time: 7.2 # s
  rangefinder: 0.03          # m
  attitude_roll_pitch: 0.01  # rad; onboard roll/pitch scatter 0.004-0.02 rad
  attitude_yaw: 0.03         # rad
  kinematic_accel: 0.195     # m/s^2/sqrt(Hz); fitted to the truth's velocity steps
  kinematic_attitude: 0.02   # rad/sqrt(s)
  yaw_offset_rw: 0.02        # rad/sqrt(s); the onboard yaw offset drifts
  target_velocity_rw: 0.2    # m/s/sqrt(s)
filter:
  gate: {uwb: 0.999, rangefinder: 0.999, attitude: 0.9999, flow: 0.999}
  estimate_target_velocity: true
