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
  # The accelerometer's slow noise in body x and y is measured in flight
  # from its own readings (a multirotor's specific force there is rotor
  # drag alone). Against motion capture it is a white noise of
  # 0.06-0.08 m/s^2/sqrt(Hz) on six UTIL flights and 0.45-0.46 on
  # 0425-traj2 and 0425-traj16, whose motors shake the accelerometer most
  # (their body-x offset in the air is -2.31 and -1.31 m/s^2, where a level
  # vehicle reads 0); measured online 0.11-0.39 and 0.51-0.53, at or above
  # it on every flight (scripts/util_sensor_facts.py, its imu lines). The
  # engine's white 0.05 holds for the first kind, not the second.
  accel_measured: true
  # m/sqrt(s). In flight the barometer's error against motion capture
  # wanders like a random walk: its change over 0.5-2 s has a spread of
  # 0.5-1.8 m per sqrt(s) on the UTIL logs with a barometer (0.3 on the
  # ground; scripts/util_sensor_facts.py), where the engine's default (weather, 0.01) would hold it to
  # centimetres and let it pull the height by metres.
  baro_offset_rw: 1.0
  # m, s. The Loco system's time differences carry, on each tag-anchor
  # link, an error that follows the tag (multipath): against motion capture
  # a difference's error spreads 0.18-0.26 m per UTIL log, 0.10-0.17 m of it
  # white, the rest correlated at 0.2-0.6 after 0.5 s
  # (scripts/util_sensor_facts.py, its tdoa lines): links of about 0.16 m
  # (the correlated 0.22 m of a difference over sqrt 2) and 1 s, modelled
  # as Gauss-Markov consider states (docs/models.md). Without them the
  # filter averages those errors as if white and reports a sigma 2-4x too
  # small.
  tdoa_link_correlated: 0.16
  tdoa_link_correlation_time: 1.0
  # m. Each link also carries a constant offset: its anchor's survey and
  # antenna delay. Fitted to the pairs' median residuals against motion
  # capture, the per-anchor offsets have an RMS of 0.039-0.094 m per UTIL
  # log, 0.071 m pooled (scripts/util_sensor_facts.py, its anchors lines).
  # They are in every difference, so no averaging removes them (the
  # differences place the flight up to 0.13 m off motion capture's); held
  # as consider states, they keep the smoother's sigma honest.
  tdoa_anchor_offset: 0.07
initial:
  # m/s^2. The in-flight offsets of the specific force reach 2.4 m/s^2 on
  # the April-2021 UTIL platform (1-2.4 m/s^2 in body x on two flights).
  accel_bias_sigma: 1.0
  # m. A two-way range's offset is mostly the tag's antenna delay, common
  # to every range of the tag, and a little each anchor's: on 0607-log00
  # the anchors' median offsets are -0.292 m in common, deviations of
  # 0.049 m RMS about it (scripts/util_sensor_facts.py, its ranges line),
  # and the time differences' per-anchor offsets are 0.071 m RMS (above).
  # The common part is learned from the start, as a receiver's clock bias
  # is (the anchors around the tag tell it from the position); each pair's
  # own part waits for the vehicle to move.
  range_bias_common_sigma: 0.5
  range_bias_sigma: 0.07
filter:
  # The flow deck reads 0.78-0.91 of motion capture's flow, by flight
  # (python scripts/util_sensor_facts.py OUT MANIFEST, its flow lines): a
  # scale no constant of the firmware's flow model holds. The engine learns
  # a factor on it from the first flow reading (prior 1, sigma 0.2).
  estimate_flow_scale: true
  # The Loco system's time differences have metre outliers: a direct path
  # lost to the floor or to the vehicle itself (after a landing the
  # differences with the floor anchors are 2.9-3.2 m off; the ground lines
  # of scripts/util_sensor_facts.py). Huber's loss keeps a linear pull for
  # each of them, and a run of them carries the filter while it lasts; the
  # platform firmware's own robust update (crazyflie-firmware,
  # kalman_core/mm_tdoa_robust.c) weighs them with Geman-McClure, whose
  # pull falls back towards zero. Started anywhere on the UTIL flights
  # (relnav reproduce --starts 0 10 20 30 40 60, against the same with
  # --config a file holding filter: {tdoa_robust: huber}): 248 rows
  # confidently wrong (0425-traj2 after its landing, 0426-traj1) -> none,
  # the filter and the smoother more accurate on every flying log.
  tdoa_robust: geman_mcclure
  # m. A link loses its direct path now and then (the tag's own body, a
  # person, the room in between): for a while it reads long, and so does
  # every difference it takes part in, the two of the TDoA2 ring with
  # opposite signs. Against motion capture the UTIL links are 0.3 m or
  # more longer than the median link 5-13% of the time, 0.6 m or more
  # 0.6-5% (python scripts/util_sensor_facts.py OUT MANIFEST, its lost
  # lines). The robust loss weighs each difference alone, against a
  # sigma widened for the links' correlation, and keeps most of such a
  # pull. The link screen fits every link's error to the last 0.1 s of
  # differences and skips the differences of a link 0.3 m (about twice
  # the links' sigma, 0.16 m) longer than the rest explain
  # (docs/models.md, "The link screen").
  tdoa_link_screen: 0.3
