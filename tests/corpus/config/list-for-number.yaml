noise:
  uwb_range: [0.03]
