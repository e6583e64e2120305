# Raw depth set-point steps 10 -> 25 -> 5 m (no prefilter: z_d jumps, z_d' = z_d'' = 0).
# Metrics: overshoot of each step, and RMS / max over the last 60 s of each hold.
name: raw_steps
description: raw set-point steps 10 -> 25 -> 5 m
scenario:
  duration: 320.0
reference:
  kind: steps
  steps: [[0.0, 10.0], [20.0, 25.0], [170.0, 5.0]]
  prefilter_omega: 0.0
metric_windows: [[110.0, 170.0], [260.0, 320.0]]
