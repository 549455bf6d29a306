noise:
  uwb_range: 3e-2
  flow: 1E-1
filter:
  lag: 1e999
