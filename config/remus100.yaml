# REMUS 100 6-DOF model parameters (Prestero 2001, MIT/WHOI MSc thesis, Tables 4.x / 5.x;
# listed in shared/spec/remus100.md). SI units, radians. Body frame origin at the centre of
# buoyancy, FRD axes; NED world frame; Fossen/SNAME notation: X..N are forces/moments,
# "_dot" = added-mass coefficient (derivative w.r.t. an acceleration), "uu_ds" = fin term.
# Quadratic damping terms are signed, e.g. Yvv multiplies v|v|; Xqq, Xrr multiply q^2, r^2.
# Every key is required; unknown keys are an error. Loaded by auv_dive_sim.remus100.load_params.

# --- rigid body and hydrostatics -------------------------------------------------------
g: 9.81                        # gravitational acceleration, m/s^2 (m = W / g)
W: 299.0                       # weight, N (Prestero)
B: 308.0                       # buoyancy, N (Prestero; another listing gives 310 N)
buoyancy_equals_weight: true   # the paper's scenario assumes W = B: when true, B := W
Ixx: 0.177                     # roll moment of inertia about the CB axes, kg m^2
Iyy: 3.45                      # pitch moment of inertia, kg m^2
Izz: 3.45                      # yaw moment of inertia, kg m^2
xg: 0.0                        # centre of gravity x (forward) w.r.t. the CB, m
yg: 0.0                        # centre of gravity y (starboard) w.r.t. the CB, m
zg: 0.0196                     # centre of gravity z (down) w.r.t. the CB, m

# --- added mass (Prestero) ---------------------------------------------------------------
Xu_dot: -0.93                  # kg
Yv_dot: -35.5                  # kg
Yr_dot: 1.93                   # kg m/rad
Zw_dot: -35.5                  # kg
Zq_dot: -1.93                  # kg m/rad
Kp_dot: -0.0704                # kg m^2/rad
Mw_dot: -1.93                  # kg m
Mq_dot: -4.88                  # kg m^2/rad
Nv_dot: 1.93                   # kg m
Nr_dot: -4.88                  # kg m^2/rad

# --- surge (X) ---------------------------------------------------------------------------
Xuu: -1.62                     # axial drag, kg/m (times u|u|)
Xwq: -35.5                     # added-mass cross term, kg/rad (times w q)
Xqq: -1.93                     # added-mass cross term, kg m/rad (times q^2)
Xvr: 35.5                      # added-mass cross term, kg/rad (times v r)
Xrr: -1.93                     # added-mass cross term, kg m/rad (times r^2)
Xprop: 3.86                    # propeller thrust at the nominal 1.54 m/s, N (balances Xuu)

# --- sway (Y) ----------------------------------------------------------------------------
Yvv: -1310.0                   # cross-flow drag, kg/m (times v|v|)
Yrr: 0.632                     # cross-flow drag, kg m/rad^2 (times r|r|)
Yuv: -28.6                     # body lift + fin lift, kg/m (times u v)
Ywp: 35.5                      # added-mass cross term, kg/rad (times w p)
Yur: 5.22                      # added mass + fin lift, kg/rad (times u r)
Ypq: 1.93                      # added-mass cross term, kg m/rad (times p q)
Yuu_dr: 9.64                   # rudder lift, kg/(m rad) (times u^2 dr)

# --- heave (Z) ---------------------------------------------------------------------------
Zww: -131.0                    # cross-flow drag, kg/m (times w|w|)
Zqq: -0.632                    # cross-flow drag, kg m/rad^2 (times q|q|)
Zuw: -28.6                     # body lift + fin lift, kg/m (times u w)
Zuq: -5.22                     # added mass + fin lift, kg/rad (times u q)
Zvp: -35.5                     # added-mass cross term, kg/rad (times v p)
Zrp: 1.93                      # added-mass cross term, kg/rad (times r p)
Zuu_ds: -9.64                  # stern-plane lift, kg/(m rad) (times u^2 ds)

# --- roll (K) ----------------------------------------------------------------------------
Kpp: -0.130                    # roll drag, kg m^2/rad^2 (times p|p|)
Kprop: -0.543                  # propeller roll torque at the nominal thrust Xprop, N m

# --- pitch (M) ---------------------------------------------------------------------------
Mww: 3.18                      # cross-flow drag, kg (times w|w|)
Mqq: -188.0                    # cross-flow drag, kg m^2/rad^2 (times q|q|)
Muw: 24.0                      # body + fin lift and Munk moment, kg (times u w)
Muq: -2.0                      # added mass + fin lift, kg m/rad (times u q)
Mvp: -1.93                     # added-mass cross term, kg m/rad (times v p)
Mrp: 4.86                      # added-mass cross term, kg m^2/rad^2 (times r p)
Muu_ds: -6.15                  # stern-plane moment, kg/rad (times u^2 ds; < 0: +ds = nose down)

# --- yaw (N) -----------------------------------------------------------------------------
Nvv: -3.18                     # cross-flow drag, kg (times v|v|)
Nrr: -94.0                     # cross-flow drag, kg m^2/rad^2 (times r|r|)
Nuv: -24.0                     # body + fin lift and Munk moment, kg (times u v)
Nur: -2.0                      # added mass + fin lift, kg m/rad (times u r)
Nwp: -1.93                     # added-mass cross term, kg m/rad (times w p)
Npq: -4.86                     # added-mass cross term, kg m^2/rad^2 (times p q)
Nuu_dr: -6.15                  # rudder moment, kg/rad (times u^2 dr)
