filter:
  lag: 0.2
 gate: {uwb: 0.99
