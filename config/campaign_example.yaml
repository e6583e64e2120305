# Example Monte Carlo campaign: the four control laws on the paper's 600 s dive scenario,
# every REMUS 100 hydrodynamic coefficient drawn within +-20 % of Prestero's value, plus
# W - B, the dfz coefficient, a water current, sensor noise, the initial state and the
# fin limit. Every controller sees the same drawn plants (paired comparison).
# Run:    campaign run config/campaign_example.yaml --out out/campaign_example
# Report: campaign report out/campaign_example
name: remus_pm20
seed: 20240601
draws: 25                         # plants; runs = draws x controllers
controllers:                      # name: controller params file (ROS 2 form)
  robust: controller_robust.yaml
  paper: controller_paper.yaml
  pid: controller_pid.yaml
  backstepping: controller_backstepping.yaml
scenario:
  file: scenario_paper.yaml       # 600 s, z_d = 10 + 3 sin(0.2 t), stern planes
  overrides: {}                   # e.g. {duration: 120.0, transient: 20.0}
uncertainty:
  coefficients:
    spread: 0.2                   # factor U(0.8, 1.2) on every hydrodynamic coefficient
    distribution: uniform         # or normal (spread = one sigma, clipped at 2 sigma)
  weight_minus_buoyancy: {uniform: [-2.0, 2.0]}    # W - B, N (paper: 0)
  dfz_coefficient: {uniform: [0.005, 0.015]}       # c in dfz = c z, 1/s (paper: 0.01)
  current_speed: {uniform: [0.0, 0.2]}             # horizontal current, m/s
  current_direction_deg: {uniform: [0.0, 360.0]}   # flows towards, from north, deg
  sensor_noise_scale: {uniform: [0.5, 2.0]}        # x the simulator's noise stds
  initial_depth: {uniform: [9.0, 11.0]}            # z0, m
  initial_pitch_deg: {uniform: [-5.0, 5.0]}        # theta0, deg
  fin_limit_deg: {uniform: [12.0, 15.0]}           # stern-plane limit, deg
divergence:
  max_depth_error: 5.0            # |e_z| (m) after the transient beyond which a run diverged
