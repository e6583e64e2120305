# Controller 'backstepping': non-adaptive backstepping on the nominal
# Prestero pitch model (model.*), same kinematic gains and filters as 'robust'.
/**:
  ros__parameters:
    law: backstepping
    u0: 1.54
    k1: 0.6
    k2: 1.5
    k3: 20.0
    derivatives: filter
    compensated: true
    theta_max: 0.6
    q_max: 0.2
    tau_max: 3.5
    accel_tau: 0.1
    filter:
      omega_theta: 10.0
      omega_q: 20.0
      zeta: 1.0
    model:
      rho: 8.33
      m_qq: -188.0
      m_uq: -2.0
      m_uw: 24.0
      m_ww: 3.18
      zg_w: 5.8604
