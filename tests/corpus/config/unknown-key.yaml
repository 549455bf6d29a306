filter:
  lag: 0.2
  output_rat: 50
