# The paper scenario with the depth loop at 20 Hz (zero-order hold between steps).
name: rate_20hz
description: paper scenario at 20 Hz control
scenario:
  duration: 600.0
  control_rate_hz: 20.0
  physics_dt: 0.01
metric_windows: [[100.0, 600.0]]
