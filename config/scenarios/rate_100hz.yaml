# The paper scenario with the depth loop at 100 Hz (zero-order hold between steps).
name: rate_100hz
description: paper scenario at 100 Hz control
scenario:
  duration: 600.0
  control_rate_hz: 100.0
  physics_dt: 0.01
metric_windows: [[100.0, 600.0]]
