# Controller 'robust' (default for vehicles): adaptive NN backstepping with the
# inverse-gain estimate rho_hat, exact (ramp-invariant) command filters with the analytic
# rates fed forward and compensated errors (any rate 2-100 Hz), speed-scheduled torque
# authority (u0 and the fin authority from the measured surge speed), a fin model (lag,
# rate, angle) fed by the achieved moment, fin-aware adaptation ('both'), the depth
# envelope's pitch barrier, a heave bias affine in depth, and composite learning of the
# planar regressor (prediction error of the pitch-rate dynamics, memory with forgetting,
# ridge to the prior), used in the torque as desired compensation weighted by its
# confidence. See doc/controller.md. tau_max is only a cap (authority: speed).
/**:
  ros__parameters:
    law: robust
    u0: 1.54
    k1: 0.45
    k2: 1.5
    k3: 20.0
    derivatives: filter
    filter:
      omega_theta: 10.0
      omega_q: 20.0
      zeta: 1.0
      rate_feedforward: true
    compensated: true
    theta_max: 0.6
    q_max: 0.2
    tau_max: 1000.0
    accel_tau: 0.1
    discretisation: exact
    envelope:
      rate: 0.3
    sigma1: 0.5
    sigma2: 1.0
    sigma3: 1.0
    adapt:
      gamma: [0.05, 0.05, 0.5, 0.02, 0.5]
      alpha: [0.05, 0.05, 0.05, 0.05, 0.05]
      L0: [0.0, 0.0, 0.0, 0.0, 0.0]
      leakage_sign: -1
      hold_on_clip: true
      L_max: 20.0
    w:
      gamma: 0.02
      leak: 0.05
      init: 0.0
      max_norm: 100.0
    gain_term: rho
    rho:
      init: 8.33
      gamma: 0.5
      alpha: 0.05
      min: 1.0
      max: 50.0
    saturation_adaptation: both
    projection: true
    z_filter:
      enabled: true
      omega: 0.5
    bias:
      gamma: 0.05
      alpha: 0.01
      init: 0.0
      max: 0.5
      depth_gamma: 0.1
      depth_scale: 10.0
    u0_source: measured
    u_min: 0.5
    u_filter_tau: 1.0
    authority: speed
    authority_margin: 0.92
    fin:
      moment_coeff: 6.15
      limit: 0.2617993877991494    # 15 deg
      rate_limit: 0.5235987755982988    # 30 deg/s
      time_constant: 0.1
    actuator_model: fins
    actuator_feedback: achieved
    basis: planar
    basis:
      extra: true
    learning:
      enabled: true
      feedforward: desired
      ff_gain: 1.0
      confidence: [0.15, 0.4]
      confidence_window: 20.0
      frozen: false
      ridge: 0.1
      rho: true
      gamma: 20.0
      lambda: 0.5
      period: 0.1
      memory: 120.0
    infeasible:
      window: 10.0
      duty: 0.5
      e_z: 0.25
