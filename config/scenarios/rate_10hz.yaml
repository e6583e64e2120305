# The paper scenario with the depth loop at 10 Hz (zero-order hold between steps).
name: rate_10hz
description: paper scenario at 10 Hz control
scenario:
  duration: 600.0
  control_rate_hz: 10.0
  physics_dt: 0.01
metric_windows: [[100.0, 600.0]]
