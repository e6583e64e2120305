"""
The issue-11 branches of ``robust`` against hand-derived single steps.

Exact (ramp-invariant) command filters with the analytic rates fed forward, exact
compensating signals and leakage, the speed schedule and speed-scheduled torque limit, the
fin model and the deficit compensation, the fin-aware hold of the tracking terms, the
envelope barrier, the heave bias affine in depth and its anti-windup (also compensated), the
planar regressor, the composite learning (update sign, memory with forgetting, ridge to the
prior, frozen weights), the confidence gate with desired compensation, the infeasibility
report and the control-period check. Every expected number is worked out here from the
equations of doc/controller.md and control-research.md, not with the law's helpers.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import make_controller, validate
from auv_dive_control.reference import Reference, ShapedReference
from auv_dive_control.state import VehicleState
from law_state import clip as _clip
from law_state import ints as _ints
from law_state import set_fields as _set

DT = 0.02
K1, K2, K3 = 0.45, 1.5, 20.0
RHO0 = 8.33
FIN_C, FIN_LIM, FIN_RATE, FIN_TC, MARGIN = 6.15, math.radians(15.0), math.radians(30.0), 0.1, 0.92
GAMMA = (0.05, 0.05, 0.5, 0.02, 0.5)
ALPHA = 0.05

# the planar regressor (name, nominal scale), written out independently of the law
SCALES = {'u': 1.5, 'w': 0.1, 'q': 0.1, 'u*u': 2.25, 'u*w': 0.15, 'u*q': 0.15, 'w*w': 0.01,
          'w*q': 0.01, 'q*q': 0.01, 'stheta': 0.3, 'cphi': 1.0, 'ctheta': 1.0,
          'stheta*stheta': 0.1, 'stheta*cphi': 0.3, 'stheta*ctheta': 0.3, 'cphi*cphi': 1.0,
          'cphi*ctheta': 1.0, 'ctheta*ctheta': 1.0, 'q|q|': 0.01, 'w|w|': 0.01}
SC = np.array(list(SCALES.values()))


def regressor(roll: float, theta: float, u: float, w: float, q: float) -> np.ndarray:
    """The unscaled planar regressor with q|q| and w|w|, by hand."""
    st, ct, cp = math.sin(theta), math.cos(theta), math.cos(roll)
    return np.array([u, w, q, u * u, u * w, u * q, w * w, w * q, q * q, st, cp, ct, st * st,
                     st * cp, st * ct, cp * cp, cp * ct, ct * ct, q * abs(q), w * abs(w)])


def _vs(z: float, theta: float, q: float, z_dot: float = 0.0, u: float = 1.54,
        w: float = 0.0, tau_ach: float | None = None, roll: float = 0.0) -> VehicleState:
    return VehicleState(0.0, np.array([0.0, 0.0, z, roll, theta, 0.0]),
                        np.array([u, 0.0, w, 0.0, q, 0.0]), z_dot, tau_ach)


def _phi(w: float, zeta: float, dt: float) -> tuple[float, float, float, float]:
    """Critically damped transition of e'' + 2 w e' + w^2 e = 0 over dt, by hand."""
    a = w * dt
    e = math.exp(-a)
    return e * (1.0 + a), dt * e, -w * w * dt * e, e * (1.0 - a)


def _ramp(w: float, dt: float, x: float, xd: float, u: float, v: float) -> tuple[float, float]:
    """Ramp-invariant step: the error to the ramp u_k - v (T - t) decays homogeneously."""
    p00, p01, p10, p11 = _phi(w, 1.0, dt)
    e0, e1 = x - u + v * dt, xd - v
    return u + p00 * e0 + p01 * e1, v + p10 * e0 + p11 * e1


def _exp(rate: float, dt: float) -> tuple[float, float]:
    e = math.exp(-rate * dt)
    return e, (1.0 - e) / rate


def test_first_torque_by_hand() -> None:
    """First step: filters start on their inputs (theta_c' = the analytic rate), priors."""
    c = make_controller({'law': 'robust'})
    tau = c.step(_vs(10.2, 0.05, 0.15, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    e_z, u0 = 0.2, 1.54
    s1 = math.tanh(e_z / 0.5)
    theta_d = K1 * e_z / u0                                 # L = 0, d_hat = 0
    zeta = 10.2 / 10.0
    dl1, dl2 = GAMMA[0] * e_z * e_z, GAMMA[1] * e_z * s1
    dd = 0.05 * e_z + 0.1 * (e_z * zeta) * zeta             # both heave-bias terms
    th_rate = (dl1 * e_z + dl2 * s1 + dd) / u0              # e_z' = 0 (z' = z_d' = 0)
    e_th = 0.05 - theta_d
    q_d0 = u0 * e_z - K2 * e_th + th_rate
    assert q_d0 > 0.2                                       # clipped at q_max: q_c' = 0
    e_q = 0.15 - 0.2
    expected = -K3 * e_q - e_th                             # W: conf 0, rho q_c' = 0
    v = _ints(c)
    assert tau == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose([v['theta_d'], v['theta_d_dot'], v['q_d'], v['q_d_dot']],
                               [theta_d, th_rate, 0.2, 0.0], rtol=1e-12)
    assert v['confidence'] == 0.0 and v['W_phi'] == 0.0


def test_speed_scheduled_torque_limit_and_u0() -> None:
    """tau_lim = margin |M_delta| u_f^2 delta_max; u_f an exact low-pass (tau_u = 1 s)."""
    c = make_controller({'law': 'robust'})
    c.step(_vs(10.0, 0.0, 0.0, u=2.3), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['u0'] == 2.3
    assert v['tau_limit'] == pytest.approx(MARGIN * FIN_C * 2.3 ** 2 * FIN_LIM, rel=1e-13)
    c.step(_vs(10.0, 0.0, 0.0, u=2.0), Reference(10.0, 0.0, 0.0), DT)
    u_f = 2.3 + (1.0 - math.exp(-DT / 1.0)) * (2.0 - 2.3)
    v = _ints(c)
    assert v['u0'] == pytest.approx(u_f, rel=1e-14)
    assert v['tau_limit'] == pytest.approx(MARGIN * FIN_C * u_f ** 2 * FIN_LIM, rel=1e-13)
    # a command above the limit is clipped there and reported limited
    c = make_controller({'law': 'robust'})
    tau = c.step(_vs(14.0, 0.0, -0.5, u=1.0), Reference(10.0, 0.0, 0.0), DT)
    lim = MARGIN * FIN_C * 1.0 * FIN_LIM
    v = _ints(c)
    assert abs(v['tau_raw']) > lim and tau == pytest.approx(math.copysign(lim, v['tau_raw']))
    assert v['saturated'] == 1.0
    # the floor u_min
    c = make_controller({'law': 'robust'})
    c.step(_vs(10.0, 0.0, 0.0, u=0.1), Reference(10.0, 0.0, 0.0), DT)
    assert _ints(c)['u0'] == 0.5
    # u0_source param, authority fixed: the paper's constants
    c = make_controller({'law': 'robust', 'u0_source': 'param', 'authority': 'fixed',
                         'tau_max': 3.5})
    c.step(_vs(10.0, 0.0, 0.0, u=2.3), Reference(10.0, 0.0, 0.0), DT)
    assert (_ints(c)['u0'], _ints(c)['tau_limit']) == (1.54, 3.5)


def test_envelope_barrier_bounds_the_pitch_command() -> None:
    """theta_up = k_env (z - z_min) / u0: ascent rate proportional to the distance to z_min;
    at the bound, theta_c' is the bound's rate k_env z' / u0."""
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    ref = ShapedReference(0.75, 0.0, 0.0, 0.5, 100.0, 0.0)
    c.step(_vs(1.5, 0.0, 0.0, z_dot=-0.3, u=1.5), ref, DT)
    v = _ints(c)
    up = 0.3 * (1.5 - 0.5) / 1.5
    assert v['theta_up'] == pytest.approx(up, rel=1e-14)
    theta_d0 = K1 * 0.75 / 1.5                              # 0.225 > 0.2
    assert theta_d0 > up and v['theta_clipped'] == 1.0
    assert v['theta_d'] == pytest.approx(up, rel=1e-14)
    assert v['theta_d_dot'] == pytest.approx(0.3 * -0.3 / 1.5, rel=1e-13)
    # above z_min the bound asks for a dive (theta_up < 0); the bound is an upper one, so a
    # command that already dives harder (theta_d0 = k1 (0.3 - 0.75)/u0 < theta_up) passes
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    c.step(_vs(0.3, 0.0, 0.0, u=1.5), ShapedReference(0.75, 0.0, 0.0, 0.5, 100.0, 0.0), DT)
    v = _ints(c)
    assert v['theta_up'] == pytest.approx(0.3 * (0.3 - 0.5) / 1.5, rel=1e-12)
    assert K1 * (0.3 - 0.75) / 1.5 < v['theta_up']
    assert v['theta_d'] == pytest.approx(K1 * (0.3 - 0.75) / 1.5, rel=1e-12)
    assert v['theta_clipped'] == 0.0
    # near z_max the lower bound binds: theta_d0 = k1 (99 - 99.75)/u0 = -0.225 is below
    # theta_lo = -k_env (100 - 99)/u0 = -0.2
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    c.step(_vs(99.0, 0.0, 0.0, u=1.5), ShapedReference(99.75, 0.0, 0.0, 0.5, 100.0, 0.0), DT)
    v = _ints(c)
    assert K1 * (99.0 - 99.75) / 1.5 < -0.3 * 1.0 / 1.5
    assert v['theta_d'] == pytest.approx(-0.3 * 1.0 / 1.5, rel=1e-12)
    assert v['theta_clipped'] == 1.0
    # no envelope: the plain pitch limit
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    c.step(_vs(1.5, 0.0, 0.0, u=1.5), Reference(0.75, 0.0, 0.0), DT)
    assert _ints(c)['theta_up'] == 0.6


def test_ramp_invariant_command_filters_with_the_rates_fed_forward_by_hand() -> None:
    """Second step: theta_c, q_c by the exact ramp-invariant step of the type-2 filters,
    their inputs' rates theta_d0' = (-z_d'' + k1 e_z' + ...)/u0 and
    q_d0' = u0 (e_z' - xi_z') - k2 (q - theta_c') + theta_c''; the exact xi steps between."""
    c = make_controller({'law': 'robust', 'z_filter.enabled': False, 'bias.gamma': 0.0,
                         'bias.depth_gamma': 0.0, 'learning.enabled': False,
                         'actuator_model': 'ideal', 'saturation_adaptation': 'none'})
    c.freeze(True)                      # L = 0 held: theta_d0 is a closed formula
    u0, wt, wq = 1.54, 10.0, 20.0
    ref0, ref1 = Reference(10.0, 0.1, 0.01), Reference(10.002, 0.1, 0.01)
    s0, s1 = _vs(10.1, 0.05, 0.02, z_dot=0.05), _vs(10.1, 0.052, 0.025, z_dot=0.04)
    c.step(s0, ref0, DT)
    # step 0: filters on their inputs
    e_z0, ezd0 = 0.1, 0.05 - 0.1
    th_d0 = (-0.1 + K1 * e_z0) / u0
    th_r0 = (-0.01 + K1 * ezd0) / u0
    th_c0, th_cd0 = th_d0, th_r0
    e_th0 = 0.05 - th_c0
    q_d00 = u0 * e_z0 - K2 * e_th0 + th_cd0
    q_r0 = u0 * ezd0 - K2 * (0.02 - th_cd0) + 0.0                    # theta_c'' = 0
    assert abs(q_d00) < 0.2
    q_c0, q_cd0 = q_d00, q_r0
    e_q0 = 0.02 - q_c0
    tau0 = -K3 * e_q0 - e_th0 + RHO0 * q_cd0
    v = _ints(c)
    np.testing.assert_allclose([v['theta_d'], v['theta_d_dot'], v['q_d'], v['q_d_dot'],
                                v['tau_raw']], [th_c0, th_cd0, q_c0, q_cd0, tau0], rtol=1e-12)
    # compensating signals after step 0 (ideal actuator, no clip: dtau = 0)
    (eq, _), (et, gt), (ez, gz) = _exp(K3 / RHO0, DT), _exp(K2, DT), _exp(K1, DT)
    xi_q1 = 0.0
    xi_t1 = gt * ((q_c0 - q_d00) + xi_q1)
    xi_z1 = gz * (-u0 * (th_c0 - th_d0) - u0 * xi_t1)
    assert xi_t1 == 0.0 and xi_z1 == 0.0              # the filters start on their inputs
    # step 1
    c.step(s1, ref1, DT)
    e_z1, ezd1 = 10.1 - 10.002, 0.04 - 0.1
    th_d1 = (-0.1 + K1 * e_z1) / u0
    th_r1 = (-0.01 + K1 * ezd1) / u0
    th_c1, th_cd1 = _ramp(wt, DT, th_c0, th_cd0, th_d1, th_r1)
    th_cdd1 = wt * wt * (th_d1 - th_c1) + 2.0 * wt * (th_r1 - th_cd1)
    e_th1 = 0.052 - th_c1
    xz_dot = -K1 * xi_z1 - u0 * (th_c1 - th_d1) - u0 * xi_t1
    q_d01 = u0 * (e_z1 - xi_z1) - K2 * e_th1 + th_cd1
    q_r1 = u0 * (ezd1 - xz_dot) - K2 * (0.025 - th_cd1) + th_cdd1
    q_c1, q_cd1 = _ramp(wq, DT, q_c0, q_cd0, q_d01, q_r1)
    v = _ints(c)
    np.testing.assert_allclose([v['theta_d'], v['theta_d_dot'], v['q_d'], v['q_d_dot']],
                               [th_c1, th_cd1, q_c1, q_cd1], rtol=1e-11)
    assert abs(th_c1 - th_d1) > 1e-6                  # the filter state was exercised
    e_q1 = 0.025 - q_c1
    np.testing.assert_allclose(v['tau_raw'], -K3 * e_q1 - (e_th1 - xi_t1) + RHO0 * q_cd1,
                               rtol=1e-11)
    # the exact compensating signals of step 1 (reported at the next step)
    xq2 = eq * xi_q1
    xt2 = et * xi_t1 + gt * ((q_c1 - q_d01) + xq2)
    xz2 = ez * xi_z1 + gz * (-u0 * (th_c1 - th_d1) - u0 * xt2)
    k = c.state.kin
    np.testing.assert_allclose([k.xi_z, k.xi_th, k.xi_q], [xz2, xt2, xq2], rtol=1e-11,
                               atol=1e-16)


def test_exact_compensating_signals_after_a_saturated_step() -> None:
    """Ideal actuator, compensate: xi_q <- (1 - e^(-a3 T))/a3 (tau_cmd - tau)/rho0, then
    xi_theta and xi_z with the new values (sequential exact first-order steps)."""
    c = make_controller({'law': 'robust', 'actuator_model': 'ideal',
                         'saturation_adaptation': 'compensate', 'z_filter.enabled': False})
    c.step(_vs(14.0, 0.0, -0.3), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['saturated'] == 1.0
    u0 = 1.54
    _, gq = _exp(K3 / RHO0, DT)
    _, gt = _exp(K2, DT)
    _, gz = _exp(K1, DT)
    xq = gq * (v['tau_cmd'] - v['tau_raw']) / RHO0
    theta_d0 = (K1 * 4.0 + 0.0) / u0                        # clipped at 0.6
    q_d0 = u0 * 4.0 - K2 * (0.0 - 0.6) + 0.0                # clipped at 0.2
    xt = gt * ((0.2 - q_d0) + xq)
    xz = gz * (-u0 * (0.6 - theta_d0) - u0 * xt)
    k = c.state.kin
    np.testing.assert_allclose([k.xi_q, k.xi_th, k.xi_z], [xq, xt, xz], rtol=1e-12)


def test_fin_model_applied_torque_and_the_deficit_in_xi_q() -> None:
    """actuator_model fins: from the measured achieved moment (angle tau_a/G), the fin's
    mean over the period (rate limit 30 deg/s, lag 0.1 s) times G is the applied torque;
    'both' feeds its deficit tau_applied - tau to xi_q."""
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    u = 1.54
    g = FIN_C * u * u
    tau_a = 0.3
    c.step(_vs(11.0, 0.0, -0.2, u=u, tau_ach=tau_a), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    cmd = v['tau_cmd'] / g
    start = tau_a / g
    # the fin slews the whole period: the distance exceeds the knee by more than rate T
    assert abs(cmd - start) - FIN_RATE * FIN_TC > FIN_RATE * DT
    mean = start + math.copysign(0.5 * FIN_RATE * DT, cmd - start)
    assert v['fin_rate_limited'] == 1.0 and v['saturated'] == 1.0
    assert v['tau_applied'] == pytest.approx(mean * g, rel=1e-12)
    _, gq = _exp(K3 / RHO0, DT)
    assert c.state.kin.xi_q == pytest.approx(gq * (mean * g - v['tau_raw']) / RHO0, rel=1e-12)
    assert c.state.fin == pytest.approx(start + math.copysign(FIN_RATE * DT, cmd - start))
    # without feedback the law's own fin angle carries over to the next period
    c = make_controller({'law': 'robust', 'actuator_feedback': 'model'})
    c.step(_vs(11.0, 0.0, -0.2, tau_ach=5.0), Reference(10.0, 0.0, 0.0), DT)
    a1 = c.state.fin
    assert a1 == pytest.approx(math.copysign(FIN_RATE * DT, _ints(c)['tau_cmd']))
    c.step(_vs(11.0, 0.0, -0.2, tau_ach=5.0), Reference(10.0, 0.0, 0.0), DT)
    assert c.state.fin == pytest.approx(a1 + math.copysign(FIN_RATE * DT, a1))
    # a small command within the knee: no limit binds, the exponential lag
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    c.step(_vs(10.0, 0.0, 0.0, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    d = v['tau_cmd'] / g
    assert abs(d) < FIN_RATE * FIN_TC and v['fin_rate_limited'] == 0.0
    e = math.exp(-DT / FIN_TC)
    assert v['tau_applied'] == pytest.approx(g * (d - d * FIN_TC * (1.0 - e) / DT), rel=1e-11)


def test_tracking_terms_only_leak_while_the_fins_are_limited() -> None:
    """'both': while limited, L3, L5, rho_hat only leak (exactly); L1, L2 and d_hat adapt."""
    l0 = [0.0, 0.0, 1.0, 0.0, 1.0]
    c = make_controller({'law': 'robust', 'adapt.L0': l0, 'z_filter.enabled': False,
                         'learning.enabled': False})
    _set(c, L_hat=(0.1, 0.2, 1.5, 0.0, 0.7), rho_hat=9.0)
    c.step(_vs(10.3, 0.0, -0.4, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['saturated'] == 1.0 and v['adapting'] == 0.0 and v['theta_clipped'] == 0.0
    dec = [math.exp(-GAMMA[i] * ALPHA * DT) for i in range(5)]
    e_z = 0.3
    s1 = math.tanh(e_z / 0.5)
    np.testing.assert_allclose(
        [v['L1'], v['L2'], v['L3'], v['L5'], v['rho_hat']],
        [dec[0] * 0.1 + DT * GAMMA[0] * e_z * e_z, dec[1] * 0.2 + DT * GAMMA[1] * e_z * s1,
         1.0 + dec[2] * 0.5, 1.0 + dec[4] * (0.7 - 1.0),
         RHO0 + math.exp(-0.5 * 0.05 * DT) * (9.0 - RHO0)], rtol=1e-13)
    # not limited: the tracking terms adapt on v_q (exact leakage plus T gamma regressor);
    # 5 mm deep asks for about 0.3 N m, a fin step (0.02 rad) below the rate knee
    # fin.rate_limit * fin.time_constant = 0.052 rad
    c = make_controller({'law': 'robust', 'adapt.L0': l0, 'z_filter.enabled': False,
                         'learning.enabled': False})
    _set(c, L_hat=(0.1, 0.2, 1.5, 0.0, 0.7), rho_hat=9.0)
    c.step(_vs(10.005, 0.0, 0.0, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    assert abs(_ints(c)['tau_cmd']) / (FIN_C * 1.54 ** 2) < FIN_RATE * FIN_TC
    v = _ints(c)
    assert v['saturated'] == 0.0 and v['adapting'] == 1.0
    e_q, qcd = v['e_q'], v['q_d_dot']
    np.testing.assert_allclose(
        [v['L3'], v['L5'], v['rho_hat']],
        [1.0 + dec[2] * 0.5 + DT * GAMMA[2] * 0.5 * e_q * e_q,
         1.0 + dec[4] * (0.7 - 1.0) + DT * GAMMA[4] * e_q * math.tanh(e_q),
         RHO0 + math.exp(-0.5 * 0.05 * DT) * (9.0 - RHO0) - DT * 0.5 * e_q * qcd],
        rtol=1e-12)


def test_tracking_terms_hold_on_the_fin_rate_limit_alone() -> None:
    """The fin (measured at -2 N m, i.e. -0.137 rad) must slew 0.16 rad > the knee
    fin.rate_limit * fin.time_constant = 0.052 rad to a small command: rate-limited, no torque
    clip, and the tracking terms (L3, L5, rho_hat) only leak ('both')."""
    l0 = [0.0, 0.0, 1.0, 0.0, 1.0]
    c = make_controller({'law': 'robust', 'adapt.L0': l0, 'z_filter.enabled': False,
                         'learning.enabled': False})
    _set(c, L_hat=(0.1, 0.2, 1.5, 0.0, 0.7), rho_hat=9.0)
    c.step(_vs(10.005, 0.0, 0.0, tau_ach=-2.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['tau_cmd'] == v['tau_raw'] and abs(v['tau_cmd']) < v['tau_limit']
    assert (v['fin_rate_limited'], v['saturated'], v['adapting']) == (1.0, 1.0, 0.0)
    dec = [math.exp(-GAMMA[i] * ALPHA * DT) for i in range(5)]
    np.testing.assert_allclose([v['L3'], v['L5'], v['rho_hat']],
                               [1.0 + dec[2] * 0.5, 1.0 + dec[4] * (0.7 - 1.0),
                                RHO0 + math.exp(-0.5 * 0.05 * DT) * (9.0 - RHO0)], rtol=1e-13)


def test_l1_l2_hold_while_theta_d_is_clipped() -> None:
    """adapt.hold_on_clip: L1_hat, L2_hat do not move while theta_d is clipped."""
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    _set(c, L_hat=(0.1, 0.2, 0.0, 0.0, 0.0))
    c.step(_vs(14.0, 0.0, 0.0, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['theta_clipped'] == 1.0 and (v['L1'], v['L2']) == (0.1, 0.2)
    c = make_controller({'law': 'robust', 'z_filter.enabled': False,
                         'adapt.hold_on_clip': False})
    _set(c, L_hat=(0.1, 0.2, 0.0, 0.0, 0.0))
    c.step(_vs(14.0, 0.0, 0.0, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['L1'] == pytest.approx(math.exp(-GAMMA[0] * ALPHA * DT) * 0.1
                                    + DT * GAMMA[0] * 16.0, rel=1e-13)


@pytest.mark.parametrize('case', ['inside', 'held', 'inward'])
def test_heave_bias_affine_in_depth_and_its_anti_windup_when_compensated(case: str) -> None:
    """d = d0_hat + d1_hat z/10; exact steps d0 <- d_i + e^(-g a T)(d0 - d_i) + T g v_z,
    d1 <- e^(-g1 a T) d1 + T g1 v_z z/10; both held while theta_d0 is clipped and the
    update pushes it further out (compensated errors: the anti-windup applies too)."""
    d0, d1, e_z = 0.05, 0.02, 0.2
    if case == 'held':
        e_z = 3.0
    elif case == 'inward':        # clipped high (0.604 > 0.6) while e_z < 0 pulls d inward
        d0, d1, e_z = 0.49, 0.49, -0.1
    z = 10.0 + e_z
    c = make_controller({'law': 'robust', 'z_filter.enabled': False,
                         'saturation_adaptation': 'none'})
    _set(c, d_hat=d0, d1_hat=d1)
    c.step(_vs(z, 0.0, 0.0, tau_ach=0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    zeta = z / 10.0
    theta_d0 = (K1 * e_z + d0 + d1 * zeta) / 1.54
    n0 = math.exp(-0.05 * 0.01 * DT) * d0 + DT * 0.05 * e_z
    n1 = math.exp(-0.1 * 0.01 * DT) * d1 + DT * 0.1 * e_z * zeta
    change = (n0 - d0) + (n1 - d1) * zeta
    clipped = abs(theta_d0) > 0.6
    theta_d = _clip(theta_d0, -0.6, 0.6)
    moving = not clipped or (theta_d0 - theta_d) * change < 0.0
    assert clipped == (case != 'inside') and moving == (case != 'held')
    assert v['theta_clipped'] == float(clipped)
    e0, e1 = (_clip(n0, -0.5, 0.5), _clip(n1, -0.5, 0.5)) if moving else (d0, d1)
    np.testing.assert_allclose([c.state.d_hat, c.state.d1_hat], [e0, e1], rtol=1e-13)
    np.testing.assert_allclose(v['d_hat'], e0 + e1 * zeta, rtol=1e-13)


def _at_learning_instant(**over):
    """robust at 10 Hz (learning every step): W, rho tracking off, so only the composite
    term moves the estimates."""
    c = make_controller({'law': 'robust', 'w.gamma': 1e-12, 'rho.gamma': 0.0,
                         'z_filter.enabled': False, **over})
    return c


A = _vs(10.1, 0.05, 0.02, z_dot=0.01, u=1.5, w=0.03, tau_ach=0.4, roll=0.02)
B = _vs(10.1, 0.06, 0.05, z_dot=0.0, u=1.52, w=0.05, tau_ach=0.9, roll=0.01)
C = _vs(10.1, 0.07, 0.06, z_dot=0.0, u=1.51, w=0.04, tau_ach=0.7, roll=0.0)


Sample = tuple[float, float, np.ndarray, np.ndarray]


def _sample(prev: VehicleState, now: VehicleState, tl: float) -> Sample:
    """(dq, tau_bar, phi_bar scaled, phi_s now) over (t_prev, t_now]."""
    ps = [regressor(s.eta[3], s.eta[4], s.nu[0], s.nu[2], s.nu[4]) / SC for s in (prev, now)]
    return ((now.nu[4] - prev.nu[4]) / tl, 0.5 * (now.tau_achieved + prev.tau_achieved),
            0.5 * (ps[0] + ps[1]), ps[1])


@pytest.mark.parametrize('ridge', [0.0, 0.1])
def test_composite_learning_update_by_hand(ridge: float) -> None:
    """From empty memory: psi = [dq_f/0.05 ; -phi_f], Q = (1-b) psi psi^T,
    r = (1-b) psi tau_f, theta -= kappa ((Q theta - r) + eps (theta - theta0)),
    kappa = T g / (1 + T g (tr Q + eps (k+1))); the next instant forgets: Q <- b Q + ..."""
    tl = 0.1
    c = _at_learning_instant(**{'learning.ridge': ridge, 'w.init': 0.01})
    c.step(A, Reference(10.0, 0.0, 0.0), tl)         # the first sample
    snap = c.get_state()                             # rho_hat off its prior: the ridge acts
    c.set_state(snap._replace(state=snap.state._replace(rho_hat=9.0)))
    theta = np.concatenate([[0.05 * 9.0], np.full(20, 0.01)])
    c.step(B, Reference(10.0, 0.0, 0.0), tl)         # a learning instant
    a = 1.0 - math.exp(-tl / 0.5)
    beta = math.exp(-tl / 120.0)
    dq, tau_bar, phi_bar, _ = _sample(A, B, tl)
    dq_f, tau_f, phi_f = a * dq, a * tau_bar, a * phi_bar
    psi = np.concatenate([[dq_f / 0.05], -phi_f])
    q_mat = (1.0 - beta) * np.outer(psi, psi)
    r = (1.0 - beta) * psi * tau_f
    g = 20.0 * tl
    kappa = g / (1.0 + g * (np.trace(q_mat) + ridge * 21))
    prior = np.concatenate([[0.05 * RHO0], np.full(20, 0.01)])
    new = theta - kappa * (q_mat @ theta - r + ridge * (theta - prior))
    st = c.state
    np.testing.assert_allclose(st.learn.Q, q_mat, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(st.learn.r, r, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(st.rho_hat, new[0] / 0.05, rtol=1e-12)
    np.testing.assert_allclose(st.W_hat * SC, new[1:], rtol=1e-9, atol=1e-14)
    assert np.linalg.norm(new - theta) > 1e-6          # the update moved the estimates
    # the prediction error with the estimates before the update
    np.testing.assert_allclose(st.learn.e_pred, psi @ theta - tau_f, rtol=1e-12)
    # next instant: the memory forgets with beta = exp(-T_l / 120 s)
    c.step(C, Reference(10.0, 0.0, 0.0), tl)
    dq2, tau_bar2, phi_bar2, _ = _sample(B, C, tl)
    dq_f2 = dq_f + a * (dq2 - dq_f)
    tau_f2 = tau_f + a * (tau_bar2 - tau_f)
    phi_f2 = phi_f + a * (phi_bar2 - phi_f)
    psi2 = np.concatenate([[dq_f2 / 0.05], -phi_f2])
    np.testing.assert_allclose(c.state.learn.Q, beta * q_mat + (1 - beta) * np.outer(psi2, psi2),
                               rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(c.state.learn.r, beta * r + (1 - beta) * psi2 * tau_f2,
                               rtol=1e-12, atol=1e-18)


def test_composite_learning_converges_to_a_known_regression() -> None:
    """A synthetic pitch dynamics rho q' = W^T phi + tau with known rho and W: repeated
    instants drive the estimates to them (no ridge; the update sign and gain are right).
    The torque is a smooth signal and the state carries its value at the sample instant (as
    the simulator's achieved moment), so the law's trapezoidal period mean is consistent."""
    rho_true = 9.5
    w_true = np.zeros(20)
    w_true[list(SCALES).index('q')] = -0.6
    w_true[list(SCALES).index('stheta')] = -5.0
    w_true[list(SCALES).index('q|q|')] = -120.0
    c = make_controller({'law': 'robust', 'w.gamma': 1e-12, 'rho.gamma': 0.0,
                         'z_filter.enabled': False, 'learning.ridge': 0.0,
                         'learning.memory': 30.0, 'actuator_model': 'ideal',
                         'basis.extra': True})
    dt, sub = 0.1, 20

    def torque(t: float) -> float:
        return 2.0 * math.sin(0.7 * t) + 1.0 * math.sin(2.3 * t) + 0.5 * math.sin(4.1 * t)

    q, th = 0.0, 0.0
    for k in range(3000):
        t = k * dt
        state = VehicleState(t, np.array([0.0, 0.0, 10.0, 0.0, th, 0.0]),
                             np.array([1.54, 0.0, 0.0, 0.0, q, 0.0]), 0.0, torque(t))
        c.step(state, Reference(10.0, 0.0, 0.0), dt)
        for i in range(sub):             # midpoint steps of the synthetic plant
            tm = t + (i + 0.5) * dt / sub
            qm = q + 0.5 * dt / sub * (w_true @ regressor(0.0, th, 1.54, 0.0, q)
                                       + torque(t + i * dt / sub)) / rho_true
            thm = th + 0.5 * dt / sub * q
            q += dt / sub * (w_true @ regressor(0.0, thm, 1.54, 0.0, qm) + torque(tm)) / rho_true
            th += dt / sub * qm
    assert abs(c.state.rho_hat - rho_true) < 0.3, c.state.rho_hat
    # at constant u and zero roll, entries are collinear (q and u q, stheta and stheta cphi,
    # the constants), so single weights are not identifiable: the function W^T phi is,
    # over the (theta, q) range the run excited
    w_phys = c.state.W_hat
    grid = [regressor(0.0, a, 1.54, 0.0, b) for a in np.linspace(-0.3, 0.3, 7)
            for b in np.linspace(-0.3, 0.3, 7)]
    f_true, f_hat = np.array([w_true @ g for g in grid]), np.array([w_phys @ g for g in grid])
    assert np.sqrt(np.mean((f_hat - f_true) ** 2) / np.mean(f_true ** 2)) < 0.1


def test_w_tracking_term_uses_the_compensated_error_by_hand() -> None:
    """Planar basis, learning off: W_s <- W0 + exp(-G1 G2 T_l)(W_s - W0) + T_l G1 v_q phi_s
    with v_q = e_q - xi_q (compensated), at a 10 Hz learning instant."""
    c = make_controller({'law': 'robust', 'learning.enabled': False, 'z_filter.enabled': False,
                         'actuator_model': 'ideal', 'authority': 'fixed', 'tau_max': 1000.0})
    c.step(A, Reference(10.0, 0.0, 0.0), 0.1)             # the first sample: no update
    snap = c.get_state()
    c.set_state(snap._replace(state=snap.state._replace(
        kin=snap.state.kin._replace(xi_q=0.05))))
    w_before = c.state.W_hat * SC
    c.step(B, Reference(10.0, 0.0, 0.0), 0.1)
    v = _ints(c)
    assert (v['saturated'], v['adapting'], v['xi_q']) == (0.0, 1.0, 0.05)
    phi_s = regressor(B.eta[3], B.eta[4], B.nu[0], B.nu[2], B.nu[4]) / SC
    expected = (math.exp(-0.02 * 0.05 * 0.1) * w_before
                + 0.1 * 0.02 * (v['e_q'] - 0.05) * phi_s)
    np.testing.assert_allclose(c.state.W_hat * SC, expected, rtol=1e-12, atol=1e-18)
    assert np.max(np.abs(expected - w_before)) > 1e-5


def test_frozen_learning_holds_the_weights_the_memory_runs() -> None:
    c = _at_learning_instant(**{'learning.frozen': True})
    c.step(A, Reference(10.0, 0.0, 0.0), 0.1)
    before = (c.state.W_hat.copy(), c.state.rho_hat)
    c.step(B, Reference(10.0, 0.0, 0.0), 0.1)
    assert np.array_equal(c.state.W_hat, before[0]) and c.state.rho_hat == before[1]
    assert np.any(c.state.learn.Q != 0.0)
    c = _at_learning_instant()                         # the same run, learning
    c.step(A, Reference(10.0, 0.0, 0.0), 0.1)
    c.step(B, Reference(10.0, 0.0, 0.0), 0.1)
    assert not np.array_equal(c.state.W_hat, before[0])


def test_confidence_gate_and_desired_compensation_by_hand() -> None:
    """c = clip((0.4 - r)/(0.4 - 0.15), 0, 1), r = sqrt(E_p/E_tau); the torque cancels
    c W^T phi(theta_c, q_c) (desired compensation); W_phi reports W^T phi(measured)."""
    c = make_controller({'law': 'robust', 'z_filter.enabled': False})
    rng = np.random.default_rng(7)
    w_phys = rng.normal(0.0, 0.05, 20)
    s = _vs(10.05, 0.04, 0.01, z_dot=0.02, u=1.5, w=0.02, tau_ach=0.2, roll=0.01)
    c.step(s, Reference(10.0, 0.0, 0.0), DT)          # first step: no prediction error yet
    assert _ints(c)['confidence'] == 0.0
    ep2, tf2 = 0.25 ** 2 * 0.04, 0.04                  # r = 0.25 -> c = 0.6
    _set(c, W_hat=w_phys, learn=c.state.learn._replace(ep2=ep2, tf2=tf2), steps=5)
    c.step(s, Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    conf = (0.4 - 0.25) / 0.25
    assert v['confidence'] == pytest.approx(conf, rel=1e-12)
    np.testing.assert_allclose(v['W_phi'], w_phys @ regressor(0.01, 0.04, 1.5, 0.02, 0.01),
                               rtol=1e-12)
    ff = conf * (w_phys @ regressor(0.01, v['theta_d'], 1.5, 0.02, v['q_d']))
    np.testing.assert_allclose(v['W_phi_ff'], ff, rtol=1e-12)
    assert abs(ff) > 1e-3
    # a bad prediction (r >= 0.4) switches the network off in the torque
    _set(c, learn=c.state.learn._replace(ep2=0.5 ** 2 * 0.04, tf2=0.04), steps=5)
    c.step(s, Reference(10.0, 0.0, 0.0), DT)
    assert _ints(c)['confidence'] == 0.0 and _ints(c)['W_phi_ff'] == 0.0


def test_infeasibility_report() -> None:
    """Infeasible: the governor moved the reference > 0.25 m, or the loop was limited most
    of the time (duty > 0.5, time constant 10 s) with |e_z| > 0.25 m."""
    c = make_controller({'law': 'robust'})
    c.step(_vs(10.0, 0.0, 0.0), ShapedReference(10.0, 0.0, 0.0, 0.5, 100.0, 0.3), DT)
    assert _ints(c)['infeasible'] == 1.0
    c.step(_vs(10.0, 0.0, 0.0), ShapedReference(10.0, 0.0, 0.0, 0.5, 100.0, -0.2), DT)
    assert _ints(c)['infeasible'] == 0.0
    c = make_controller({'law': 'robust'})
    a = 1.0 - math.exp(-DT / 10.0)
    duty = 0.0
    for k in range(60):                                # 4 m too deep: clipped every step
        c.step(_vs(14.0, 0.0, 0.0), Reference(10.0, 0.0, 0.0), DT)
        duty += a * (1.0 - duty)
        assert _ints(c)['sat_duty'] == pytest.approx(duty, rel=1e-12)
        assert _ints(c)['infeasible'] == float(duty > 0.5)
    assert duty < 0.5
    _set(c, sat_duty=0.6)
    c.step(_vs(14.0, 0.0, 0.0), Reference(10.0, 0.0, 0.0), DT)
    assert _ints(c)['infeasible'] == 1.0


def test_control_period_is_validated() -> None:
    """robust: dt <= 1.25 rho0/k3 = 0.52 s (2 Hz accepted, 1 Hz refused, clear error)."""
    c = make_controller({'law': 'robust'})
    assert c.max_period == pytest.approx(1.25 * RHO0 / K3)
    c.step(_vs(10.0, 0.0, 0.0), Reference(10.0, 0.0, 0.0), 0.5)
    with pytest.raises(ValueError, match=r"too long for law 'robust/paper'.*1.25 rho.init / k3"):
        c.step(_vs(10.0, 0.0, 0.0), Reference(10.0, 0.0, 0.0), 1.0)


def test_learning_parameters_are_validated() -> None:
    with pytest.raises(ParameterError, match='r_lo < r_hi'):
        validate({'law': 'robust', 'learning.confidence': [0.5, 0.2]})
    with pytest.raises(ParameterError, match="learning.enabled needs basis: 'planar'"):
        validate({'law': 'robust', 'basis': 'paper', 'learning.feedforward': 'state'})
    with pytest.raises(ParameterError, match="rate_feedforward needs discretisation"):
        validate({'law': 'robust', 'discretisation': 'euler'})


def test_tracked_weights_and_norm_report_the_planar_weights() -> None:
    c = make_controller({'law': 'robust'})
    w = np.arange(20, dtype=float) * 0.01
    _set(c, W_hat=w)
    c.set_params(c.params)                   # retune refreshes the report from W_hat
    c.step(_vs(10.0, 0.0, 0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    names = list(SCALES)
    assert v['W[q_dot]'] == 0.0                   # not in the planar basis
    for n in ('w', 'q', 'u*w', 'u*q', 'q*q', 'stheta', 'ctheta'):
        assert v[f'W[{n}]'] == w[names.index(n)]
    assert v['W_norm'] == pytest.approx(np.linalg.norm(w * SC), rel=1e-13)
