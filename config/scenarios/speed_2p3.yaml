# The paper scenario at a surge speed of 2.3 m/s (the laws keep their 1.54 m/s tuning;
# u0 and the fin authority come from the measured speed).
name: speed_2p3
description: paper scenario at 2.3 m/s
scenario:
  duration: 600.0
  u0: 2.3
  initial_nu: [2.3, 0.0, 0.0, 0.0, 0.0, 0.0]
metric_windows: [[100.0, 600.0]]
