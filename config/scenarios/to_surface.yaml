# A raw set-point of 0 m from 10 m: the envelope keeps the reference at z_min + margin
# (0.75 m) and the pitch barrier keeps the vehicle below z_min = 0.5 m.
name: to_surface
description: raw set-point 10 -> 0 m (clipped to 0.75 m by the envelope)
scenario:
  duration: 200.0
reference:
  kind: steps
  steps: [[0.0, 10.0], [5.0, 0.0]]
  prefilter_omega: 0.0
metric_windows: [[140.0, 200.0]]
