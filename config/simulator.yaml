# Parameters of the simulator node (ROS 2 form). Keys below are the fields of
# auv_dive_sim.plant.SimConfig (SI units, radians); SimConfig.from_yaml reads this file.
# Doubles are written with a decimal point (ROS 2 rejects an int for a double parameter).
/**:
  ros__parameters:
    dt: 0.01                      # physics step, s (fixed-step RK4)
    actuator_mode: ideal          # ideal: the paper's pitch torque enters the moment
                                  #   equation directly; fins: made by the stern planes,
                                  #   ds = tau / (Muu_ds u^2), limited and lagged
    fin_limit: 0.2617993877991494        # stern-plane / rudder limit, rad (15 deg)
    fin_rate_limit: 0.5235987755982988   # fin slew-rate limit, rad/s (30 deg/s)
    fin_time_constant: 0.1        # first-order fin lag, s (0.0 = none)
    fin_speed_floor: 0.5          # surge speed floor in tau -> ds near u = 0, m/s
    speed: 1.54                   # surge speed set-point before any cmd/speed, m/s
    speed_kp: 30.0                # speed hold: thrust = -Xuu u_c|u_c| + kp e + ki int e, N/(m/s)
    speed_ki: 10.0                # speed-hold integral gain, N/m
    thrust_max: 20.0              # propeller thrust limit (both directions), N
    torque_limit: 100.0           # ideal pitch-torque limit (both directions), N m: larger
                                  #   commands are clipped (and reported)
    speed_max: 2.5                # largest surge speed set-point (both directions), m/s
    dfz_enabled: true             # the paper's exogenous heave term dfz = dfz_gain * z in z'
    dfz_gain: 0.01                # c in dfz = c z, 1/s (paper: 0.01)
    current_enabled: false        # constant water current
    current_ned: [0.0, 0.0, 0.0]  # current velocity (north, east, down), m/s
    noise_enabled: false          # Gaussian noise on the measurement
    noise_seed: 0                 # seed of the noise generator (int)
    noise_position_std: 0.1       # x, y noise, m
    noise_depth_std: 0.01         # depth noise, m
    noise_attitude_std: 0.002     # roll/pitch/yaw noise, rad
    noise_velocity_std: 0.01      # u, v, w noise, m/s
    noise_rate_std: 0.001         # p, q, r noise, rad/s
    noise_depth_rate_std: 0.005   # measured depth-rate noise, m/s
    noise_acceleration_std: 0.01  # body acceleration noise, m/s^2 (rad/s^2)
    initial_eta: [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]   # x, y, z (NED, m), phi, theta, psi (rad)
    initial_nu: [1.54, 0.0, 0.0, 0.0, 0.0, 0.0]    # u, v, w (m/s), p, q, r (rad/s), FRD
    vehicle_file: remus100.yaml   # vehicle parameters: a name in config/ or a path
