# The paper scenario at a surge speed of 1.2 m/s (the laws keep their 1.54 m/s tuning;
# u0 and the fin authority come from the measured speed).
name: speed_1p2
description: paper scenario at 1.2 m/s
scenario:
  duration: 600.0
  u0: 1.2
  initial_nu: [1.2, 0.0, 0.0, 0.0, 0.0, 0.0]
metric_windows: [[100.0, 600.0]]
