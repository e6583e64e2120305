# Controller 'robust' (default for vehicles): adaptive NN backstepping with the
# inverse-gain estimate rho_hat, pitch/rate limits, command filters with compensated
# errors, adaptation frozen while the torque exceeds tau_max, projection, a complementary
# depth filter (depth-sensor noise) and an adaptive heave-bias estimate (integral action on
# W - B, fin lift and dfz); k1 lowered 0.6 -> 0.45 for margin with the bias integrator.
# Tuned on the REMUS 100 with stern planes at +-15 deg (auv_dive_control tests).
auv_dive_controller:
  ros__parameters:
    law: robust
    u0: 1.54
    k1: 0.45
    k2: 1.5
    k3: 20.0
    derivatives: filter
    compensated: true
    theta_max: 0.6
    q_max: 0.2
    tau_max: 3.5
    accel_tau: 0.1
    sigma1: 0.5
    sigma2: 1.0
    sigma3: 1.0
    gain_term: rho
    saturation_adaptation: freeze
    projection: true
    filter:
      omega_theta: 10.0
      omega_q: 20.0
      zeta: 1.0
    adapt:
      gamma: [0.05, 0.05, 0.5, 0.02, 0.5]
      alpha: [0.05, 0.05, 0.05, 0.05, 0.05]
      L0: [0.0, 0.0, 0.0, 0.0, 0.0]
      leakage_sign: -1
      L_max: 20.0
    w:
      gamma: 0.02
      leak: 0.05
      init: 0.0
      max_norm: 50.0
    z_filter:
      enabled: true
      omega: 0.5
    bias:
      gamma: 0.05
      alpha: 0.01
      init: 0.0
      max: 0.5
    rho:
      init: 8.33
      gamma: 0.5
      alpha: 0.05
      min: 1.0
      max: 50.0
