# Controller 'pid': successive-loop depth -> pitch -> torque PID with the
# -z_d'/u feed-forward, conditional-integration anti-windup, the depth gains scheduled by
# u_nominal/u (measured surge speed), the speed-scheduled fin authority and the envelope's
# pitch barrier; kd_theta 40, ki_z 0.1 (a fair baseline on raw steps, doc/controller.md).
/**:
  ros__parameters:
    law: pid
    u0: 1.54
    feedforward: true
    kp_z: 1.0
    ki_z: 0.1
    kd_z: 1.0
    theta_max: 0.6
    kp_theta: 40.0
    ki_theta: 5.0
    kd_theta: 40.0
    tau_max: 1000.0
    int_z_max: 0.3
    int_theta_max: 3.0
    z_filter:
      enabled: true
      omega: 0.5
    u0_source: measured
    u_min: 0.5
    u_filter_tau: 1.0
    u_nominal: 1.54
    gain_schedule: true
    authority: speed
    authority_margin: 0.92
    fin:
      moment_coeff: 6.15
      limit: 0.2617993877991494    # 15 deg
    envelope:
      rate: 0.3
    rho_nominal: 8.33
