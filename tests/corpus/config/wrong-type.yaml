filter:
  lag: fast
