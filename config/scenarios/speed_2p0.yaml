# The paper scenario at a surge speed of 2.0 m/s (the laws keep their 1.54 m/s tuning;
# u0 and the fin authority come from the measured speed).
name: speed_2p0
description: paper scenario at 2.0 m/s
scenario:
  duration: 600.0
  u0: 2.0
  initial_nu: [2.0, 0.0, 0.0, 0.0, 0.0, 0.0]
metric_windows: [[100.0, 600.0]]
