# Controller 'pid': successive-loop depth -> pitch -> torque PID with the
# -z_d'/u0 feed-forward and conditional-integration anti-windup.
auv_dive_controller:
  ros__parameters:
    law: pid
    u0: 1.54
    feedforward: true
    kp_z: 1.0
    ki_z: 0.05
    kd_z: 1.0
    theta_max: 0.6
    kp_theta: 40.0
    ki_theta: 5.0
    kd_theta: 25.0
    tau_max: 3.5
    int_z_max: 0.3
    int_theta_max: 3.0
    z_filter:
      enabled: true
      omega: 0.5
