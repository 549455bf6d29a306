requesters_b:
- [0.2, 0.2, 0.0]
- [-0.2, -0.2, 0.0]
responders_t:
- [2.0, 0.0, 0.5]
- [-1.0, 1.7, 1.5]
- [-1.0, -1.7, 0.2]
target_height: yes
