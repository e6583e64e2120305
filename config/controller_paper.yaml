# Controller 'paper': the corrected law of shared/spec/control-law.md with the
# paper's settings (4.3): k1 = 2, k2 = 3, k3 = 2, sigma = 1, alpha_i = 0.005, gamma_i = 0.02,
# L_i0 = 0; Gamma1 = 0.02 I, Gamma2 = 0.005 I, W0 = 0 (unstated in the paper; our choice).
# tau_max = 1000 N m means no effective clip (the paper's ideal torque actuator).
/**:
  ros__parameters:
    law: paper
    u0: 1.54
    k1: 2.0
    k2: 3.0
    k3: 2.0
    derivatives: nominal
    compensated: false
    theta_max: 1.5707963267948966
    q_max: 10.0
    tau_max: 1000.0
    accel_tau: 0.1
    sigma1: 1.0
    sigma2: 1.0
    sigma3: 1.0
    gain_term: L4
    saturation_adaptation: none
    projection: false
    filter:
      omega_theta: 10.0
      omega_q: 20.0
      zeta: 1.0
    adapt:
      gamma: [0.02, 0.02, 0.02, 0.02, 0.02]
      alpha: [0.005, 0.005, 0.005, 0.005, 0.005]
      L0: [0.0, 0.0, 0.0, 0.0, 0.0]
      leakage_sign: -1
      L_max: 100.0
    w:
      gamma: 0.02
      leak: 0.005
      init: 0.0
      max_norm: 100.0
    rho:
      init: 8.33
      gamma: 0.5
      alpha: 0.05
      min: 1.0
      max: 50.0
