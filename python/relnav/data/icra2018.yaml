# relnav's one engine configuration for the ICRA 2018 flight logs
# (shared/data/icra2018): every log gets the same settings; only the
# manifest's facts (responder set, attitude convention, window) differ.
motion_model: kinematic
noise:
  uwb_range: 0.035
  rangefinder: 0.03
  attitude_roll_pitch: 0.01
  attitude_yaw: 0.03
  kinematic_accel: 1.0
  kinematic_attitude: 0.1
filter:
  gate: {uwb: 0.999, rangefinder: 0.999, attitude: 0.9999, flow: 0.999}
