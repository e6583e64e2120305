# The paper's scenario (section 4): z_d = 10 + 3 sin(0.2 t), u = 1.54 m/s, dfz = 0.01 z,
# stern planes +-15 deg, 30 deg/s, 0.1 s lag; 50 Hz control; metrics for t >= 100 s.
name: paper
description: paper scenario, stern planes, 50 Hz
scenario:
  duration: 600.0
  control_rate_hz: 50.0
metric_windows: [[100.0, 600.0]]
