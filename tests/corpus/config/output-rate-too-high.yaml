filter:
  output_rate: 1.0e+6
