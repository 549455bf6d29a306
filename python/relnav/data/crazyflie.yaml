# relnav's settings for the Crazyflie 2.x platform (its uSD-card event
# logs, imported with `relnav import crazyflie`): properties of the
# platform's sensors, the same for every log, merged into each imported
# rig.yaml under the anchors and the tag.
noise:
  # 1/s. The flow deck's counts are 0.2 1/s apart at 100 Hz (one count,
  # through the firmware's flow model), and the de-rotated flow scatters
  # 0.4 1/s about motion capture in flight (UTIL logs).
  flow: 0.5
  # m/s^3/sqrt(Hz). In flight the accelerometer's offset follows the
  # motors' vibration (rectification), so it moves with the throttle.
  accel_bias_rw: 0.05
initial:
  # m/s^2. The in-flight offsets of the specific force reach 2.4 m/s^2 on
  # the April-2021 UTIL platform (1-2.4 m/s^2 in body x on two flights).
  accel_bias_sigma: 1.0
