# Near-surface dive: start at 0.5 m (the default envelope minimum), raw set-point 30 m.
name: dive_from_surface
description: raw dive 0.5 -> 30 m from the envelope minimum
scenario:
  duration: 200.0
  initial_eta: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
reference:
  kind: steps
  steps: [[0.0, 0.5], [5.0, 30.0]]
  prefilter_omega: 0.0
metric_windows: [[140.0, 200.0]]
