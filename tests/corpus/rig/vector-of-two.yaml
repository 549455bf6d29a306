requesters_b:
- [0.2, 0.2, 0.0]
- [-0.2, -0.2]
responders_t:
- [2.0, 0.0, 0.5]
