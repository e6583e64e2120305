# The paper scenario with the depth loop at 5 Hz (zero-order hold between steps).
name: rate_5hz
description: paper scenario at 5 Hz control
scenario:
  duration: 600.0
  control_rate_hz: 5.0
  physics_dt: 0.01
metric_windows: [[100.0, 600.0]]
