# The paper's diving scenario (section 4), plain YAML for auv_dive_sim.scenario.
# z_d = 10 + 3 sin(0.2 t), u0 = 1.54 m/s, dfz = 0.01 z, rudder zero, 600 s.
model: remus100            # 'remus100' (6-DOF Plant) or 'diving3' (the paper's 3-state model)
duration: 600.0            # simulated time, s
physics_dt: 0.01           # plant RK4 step, s (must divide the control period)
control_rate_hz: 50.0      # controller rate, Hz (zero-order hold between steps)
reference:
  mean: 10.0               # m
  amplitude: 3.0           # m
  omega: 0.2               # rad/s
dfz_gain: 0.01             # dfz = c z, 1/s (the paper's unbounded exogenous heave term)
actuator_mode: fins        # 'ideal' pitch torque (paper) or 'fins' (stern planes)
fin_limit_deg: 15.0        # stern-plane limit, deg
u0: 1.54                   # surge speed set-point, m/s
initial_eta: [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]   # x, y, z (m), phi, theta, psi (rad)
initial_nu: [1.54, 0.0, 0.0, 0.0, 0.0, 0.0]    # u, v, w (m/s), p, q, r (rad/s)
transient: 100.0           # metrics use t >= transient, s
divergence_bound: 5.0      # |e_z| beyond this after the transient = diverged, m
