# The rig of the ICRA 2018 dataset (shared/data/icra2018/MANIFEST.yaml), for
# the importer's corpus cases. Only good.csv is listed: each case file is
# imported as a log the manifest has never seen (responders by layout,
# attitude convention detected).
rig:
  requesters_b:
    - [0.172, 0.283, 0.004]
    - [0.182, -0.280, -0.006]
    - [-0.376, -0.293, 0.003]
    - [-0.386, 0.262, 0.000]
  responder_sets:
    far_static_w:
      - [0.369, 3.474, 1.733]
      - [-0.625, 3.461, 1.770]
    moving_target_t:
      - [-0.700, -0.019, 1.428]
      - [0.338, -0.012, 1.419]
logs:
  good:
    file: good.csv
    kind: static-target flight, responders far_static_w
    columns: 28
    window: [0.05, 0.15]
    flow: false
    attitude_convention: A
    onboard_rmse: [0.1, 0.1, 0.1]
    onboard_sd: [0.05, 0.05, 0.05]
