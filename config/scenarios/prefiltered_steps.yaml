# The same set-point steps through the third-order prefilter (omega = 0.1 rad/s).
name: prefiltered_steps
description: prefiltered set-point steps 10 -> 25 -> 5 m
scenario:
  duration: 320.0
reference:
  kind: steps
  steps: [[0.0, 10.0], [20.0, 25.0], [170.0, 5.0]]
  prefilter_omega: 0.1
metric_windows: [[110.0, 170.0], [260.0, 320.0]]
