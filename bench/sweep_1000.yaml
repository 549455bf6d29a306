# 1000 runs of a 150 s flight: every rig parameter of `relnav sweep`, one at
# a time around the paper's rig (20 parameter points x 50 seeds).
#   relnav sweep bench/sweep_1000.yaml --out out/sweep_1000
duration: 150
seeds: 50
design: one_at_a_time
parameters:
  antenna_square: [0.3, 0.55, 0.8, 1.1, 1.4]    # m (paper 0.55)
  responder_baseline: [0.5, 1.0, 2.0, 3.0]      # m (paper 1.0)
  uwb_range: [0.01, 0.03, 0.05, 0.1, 0.2]       # m (the paper's logs: 0.03)
  uwb_rate: [20, 35, 100, 140]                  # Hz (paper 69, the baseline)
  flow: [true, false]
  target_speed: [0.0, 0.1, 0.3, 0.5]            # m/s
