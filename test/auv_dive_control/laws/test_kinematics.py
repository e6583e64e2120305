"""
Steps 1-2 of the backstepping laws against hand-derived numbers (control-law.md).

Command filters (3.4), (3.9) and their semi-implicit Euler recursion, their damping
(analytic step responses), the compensated errors and the compensating signals xi_z,
xi_theta, xi_q with their signs. Every expected number is computed here from the
equations, not with the law's helpers.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.laws import make_controller
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState

DT = 0.02
U0 = 1.54

# robust with the branches before issue 11 (Euler filters and compensating signals, no
# fin model, constant u0 and tau_max): the old oracles below test them (exact steps:
# test_robust.py)
LEGACY = {'discretisation': 'euler', 'filter.rate_feedforward': False, 'envelope.rate': 0.0,
          'u0_source': 'param', 'authority': 'fixed', 'tau_max': 3.5,
          'actuator_model': 'ideal', 'basis': 'paper', 'learning.enabled': False,
          'learning.feedforward': 'state', 'learning.period': 0.0,
          'adapt.hold_on_clip': False, 'bias.depth_gamma': 0.0}


def _state(z: float, theta: float, q: float, z_dot: float = 0.0,
           tau_achieved: float | None = None) -> VehicleState:
    return VehicleState(0.0, np.array([0.0, 0.0, z, 0.0, theta, 0.0]),
                        np.array([U0, 0.0, 0.0, 0.0, q, 0.0]), z_dot, tau_achieved)


def _internals(c) -> dict[str, float]:
    return dict(zip(c.internal_names, c.internals().tolist()))


def _clip(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


# (z, theta, q, z_d, z_d_dot) per step: a varied sequence, nothing at a limit
_INPUTS = [(10.4, 0.05, 0.01, 10.0, 0.3), (10.35, 0.08, 0.03, 10.05, 0.28),
           (10.3, 0.12, 0.02, 10.1, 0.25), (10.22, 0.1, -0.01, 10.15, 0.2),
           (10.2, 0.07, -0.03, 10.2, 0.15)]


def test_command_filters_follow_their_recursion_with_damping() -> None:
    """theta and q filters: x'' = w^2 (u - x) - 2 zeta w x', semi-implicit Euler, by hand."""
    k1, k2, l1, l2 = 2.0, 3.0, 0.3, 0.2
    wt, wq, zeta = 4.0, 7.0, 0.7
    c = make_controller({'law': 'paper', 'derivatives': 'filter', 'filter.zeta': zeta,
                         'filter.omega_theta': wt, 'filter.omega_q': wq,
                         'adapt.L0': [l1, l2, 0.0, 0.0, 0.0]})
    c.freeze(True)                   # L1, L2 stay at L0: theta_d is a closed formula
    th_c = th_c_dot = q_c = q_c_dot = 0.0
    for k, (z, theta, q, z_d, z_d_dot) in enumerate(_INPUTS):
        c.step(_state(z, theta, q), Reference(z_d, z_d_dot, 0.0), DT)
        e_z = z - z_d
        theta_d = (-z_d_dot + (k1 + l1) * e_z + l2 * math.tanh(e_z)) / U0      # (3.4)
        if k == 0:
            th_c, th_c_dot = theta_d, 0.0
        else:
            th_c_dot += DT * (wt * wt * (theta_d - th_c) - 2.0 * zeta * wt * th_c_dot)
            th_c += DT * th_c_dot
        q_d = U0 * e_z - k2 * (theta - th_c) + th_c_dot                         # (3.9)
        if k == 0:
            q_c, q_c_dot = q_d, 0.0
        else:
            q_c_dot += DT * (wq * wq * (q_d - q_c) - 2.0 * zeta * wq * q_c_dot)
            q_c += DT * q_c_dot
        v = _internals(c)
        np.testing.assert_allclose([v['theta_d'], v['theta_d_dot'], v['q_d'], v['q_d_dot']],
                                   [th_c, th_c_dot, q_c, q_c_dot], rtol=1e-12, atol=1e-15,
                                   err_msg=f'step {k}')
        np.testing.assert_allclose([v['e_theta'], v['e_q']], [theta - th_c, q - q_c],
                                   rtol=1e-12, atol=1e-15)
    assert th_c_dot != 0.0 and q_c_dot != 0.0          # the damping terms were exercised


@pytest.mark.parametrize('zeta', [1.0, 0.5])
def test_theta_filter_step_response_matches_the_analytic_one(zeta: float) -> None:
    """A step of theta_d: critically damped (no overshoot) or 16.3 % overshoot at zeta 0.5."""
    w, dt = 4.0, 0.001
    c = make_controller({'law': 'paper', 'derivatives': 'filter', 'filter.zeta': zeta,
                         'filter.omega_theta': w, 'q_max': 10.0})
    c.freeze(True)
    c.step(_state(10.0, 0.0, 0.0), Reference(10.0, 0.0, 0.0), dt)    # theta_c starts at 0
    target = 2.0 * 0.5 / U0                  # theta_d = k1 e_z / u0 (L_hat = L0 = 0)
    out = []
    for _ in range(3000):
        c.step(_state(10.5, 0.0, 0.0), Reference(10.0, 0.0, 0.0), dt)
        out.append(c.internals()[c.internal_names.index('theta_d')])
    t = dt * np.arange(1, 3001)
    if zeta == 1.0:
        analytic = target * (1.0 - (1.0 + w * t) * np.exp(-w * t))
    else:
        wd = w * math.sqrt(1.0 - zeta * zeta)
        analytic = target * (1.0 - np.exp(-zeta * w * t) * (
            np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta * zeta) * np.sin(wd * t)))
    np.testing.assert_allclose(out, analytic, atol=0.01 * target)
    overshoot = max(out) / target - 1.0
    expect = 0.0 if zeta == 1.0 else math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))
    assert abs(overshoot - expect) < 0.01, (overshoot, expect)


def test_compensated_errors_and_compensating_signals_by_hand() -> None:
    """
    xi_z' = -k1 xi_z - u0 (theta_c - theta_d0) - u0 xi_theta,
    xi_theta' = -k2 xi_theta + (q_c - q_d0) + xi_q, rho0 xi_q' = -k3 xi_q + dtau;
    v_z = e_z - xi_z enters q_d, v_theta = e_theta - xi_theta enters the torque.
    """
    k1, k2, k3, th_max, q_max, wt, wq = 0.45, 1.5, 20.0, 0.6, 0.2, 10.0, 20.0
    l1, l2, l3, l5, rho0, tau_max = 0.1, 0.05, 0.2, 0.3, 8.33, 3.5
    c = make_controller({'law': 'robust', **LEGACY, 'saturation_adaptation': 'compensate',
                         'z_filter.enabled': False, 'bias.gamma': 0.0,
                         'adapt.L0': [l1, l2, l3, 0.0, l5]})
    c.freeze(True)                   # estimates at their initial values (W = 0, rho = rho0)
    s1 = math.tanh

    def theta_d0(e_z: float, z_d_dot: float) -> float:
        return (-z_d_dot + (k1 + l1) * e_z + l2 * s1(e_z / 0.5)) / U0

    # step 0: theta_d0 beyond the pitch limit and q_d beyond the rate limit
    z0, th0, q0 = 14.0, 0.0, 0.0
    tau0 = c.step(_state(z0, th0, q0), Reference(10.0, 0.0, 0.0), DT)
    td0 = theta_d0(4.0, 0.0)
    assert td0 > th_max
    th_c0 = th_max
    qd0_0 = U0 * 4.0 - k2 * (th0 - th_c0) + 0.0
    q_c0 = _clip(qd0_0, q_max)
    e_q0 = q0 - q_c0
    raw0 = -k3 * e_q0 - (th0 - th_c0) - 0.5 * l3 * e_q0 - l5 * math.tanh(e_q0)
    v = _internals(c)
    np.testing.assert_allclose(v['tau_raw'], raw0, rtol=1e-12)
    assert tau0 == _clip(raw0, tau_max) and v['saturated'] == 1.0
    xi_z1 = DT * (-U0 * (th_c0 - td0))                  # > 0: theta_c lags theta_d0
    xi_th1 = DT * (q_c0 - qd0_0)                        # < 0: q_c lags q_d0
    xi_q1 = DT * (tau0 - raw0) / rho0                   # no achieved torque yet: own clip
    assert xi_z1 > 0.0 > xi_th1 and xi_q1 != 0.0
    # step 1: with the achieved torque; every xi is now nonzero
    z1, th1, q1, ach1 = 13.9, 0.05, 0.02, 1.2
    tau1 = c.step(_state(z1, th1, q1, tau_achieved=ach1), Reference(10.0, 0.1, 0.0), DT)
    v = _internals(c)
    np.testing.assert_allclose([v['xi_z'], v['xi_theta'], v['xi_q']], [xi_z1, xi_th1, xi_q1],
                               rtol=1e-12)
    e_z1 = z1 - 10.0
    td1 = theta_d0(e_z1, 0.1)
    th_c_dot1 = DT * (wt * wt * (_clip(td1, th_max) - th_c0))
    th_c1 = th_c0 + DT * th_c_dot1
    e_th1 = th1 - th_c1
    qd0_1 = U0 * (e_z1 - xi_z1) - k2 * e_th1 + th_c_dot1            # (3.9) on v_z
    q_c_dot1 = DT * (wq * wq * (_clip(qd0_1, q_max) - q_c0))
    q_c1 = q_c0 + DT * q_c_dot1
    e_q1 = q1 - q_c1
    raw1 = (-k3 * e_q1 - (e_th1 - xi_th1) - 0.5 * l3 * e_q1 - l5 * math.tanh(e_q1)
            + rho0 * q_c_dot1)                                      # (3.15) on v_theta
    np.testing.assert_allclose([v['e_theta'], v['e_q'], v['tau_raw']], [e_th1, e_q1, raw1],
                               rtol=1e-12)
    # step 2 reports the signals after step 1's update
    c.step(_state(13.8, 0.08, 0.03), Reference(10.0, 0.1, 0.0), DT)
    xi_z2 = xi_z1 + DT * (-k1 * xi_z1 - U0 * (th_c1 - td1) - U0 * xi_th1)
    xi_th2 = xi_th1 + DT * (-k2 * xi_th1 + (q_c1 - qd0_1) + xi_q1)
    xi_q2 = xi_q1 + DT * (-k3 * xi_q1 + (ach1 - tau0)) / rho0       # achieved - commanded
    v = _internals(c)
    np.testing.assert_allclose([v['xi_z'], v['xi_theta'], v['xi_q']], [xi_z2, xi_th2, xi_q2],
                               rtol=1e-12)
    assert tau1 == _clip(raw1, tau_max)


def test_uncompensated_law_keeps_the_compensating_signals_at_zero() -> None:
    c = make_controller({'law': 'robust', **LEGACY, 'compensated': False,
                         'saturation_adaptation': 'compensate'})
    for k in range(5):
        c.step(_state(14.0 - 0.1 * k, 0.0, 0.0, tau_achieved=1.0), Reference(10.0, 0.0, 0.0),
               DT)
        v = _internals(c)
        assert v['xi_z'] == v['xi_theta'] == v['xi_q'] == 0.0


def test_nominal_derivatives_first_step_by_hand() -> None:
    """(3.4), (3.9), (3.15) with analytic theta_d', q_d' at the first step (W = 0)."""
    c = make_controller({'law': 'paper', 'adapt.L0': [0.1, 0.2, 0.3, 0.4, 0.5]})
    z, th, q, zdot = 10.5, 0.1, 0.02, -0.1
    ref = Reference(10.0, 0.3, 0.01)
    tau = c.step(_state(z, th, q, zdot), ref, DT)
    u0, k1, k2, k3 = 1.54, 2.0, 3.0, 2.0
    l1, l2, l3, l4, l5 = 0.1, 0.2, 0.3, 0.4, 0.5
    g = 0.02
    e_z = 0.5
    s1 = math.tanh(e_z)
    th_d = (-0.3 + (k1 + l1) * e_z + l2 * s1) / u0
    dl1 = g * e_z * e_z            # L_hat = L0 (initial estimate = leakage target)
    dl2 = g * e_z * s1
    ez_dot = zdot - 0.3
    s1d = (1 - s1 * s1) * ez_dot
    th_d_dot = (-0.01 + dl1 * e_z + (k1 + l1) * ez_dot + dl2 * s1 + l2 * s1d) / u0
    ez_dd = -u0 * q - 0.01                                        # nominal z'' = -u0 q
    s1dd = (1 - s1 * s1) * (ez_dd - 2 * s1 * ez_dot ** 2)
    th_d_dd = (0.0 + 2 * dl1 * ez_dot + (k1 + l1) * ez_dd + 2 * dl2 * s1d + l2 * s1dd) / u0
    e_th = th - th_d
    q_d = u0 * e_z - k2 * e_th + th_d_dot
    q_d_dot = u0 * ez_dot - k2 * (q - th_d_dot) + th_d_dd
    e_q = q - q_d
    expect = (-k3 * e_q - e_th - 0.0 - 0.5 * l3 * e_q
              - l4 * q_d_dot * math.tanh(e_q * q_d_dot) - l5 * math.tanh(e_q))
    np.testing.assert_allclose(tau, expect, rtol=1e-13)
    v = _internals(c)
    np.testing.assert_allclose([v['theta_d_dot'], v['q_d_dot']], [th_d_dot, q_d_dot],
                               rtol=1e-13)


def test_nominal_derivatives_are_zero_at_the_limits() -> None:
    """theta_d clipped: theta_d' = theta_d'' = 0; q_d clipped: q_d = q_max, q_d' = 0."""
    c = make_controller({'law': 'paper', 'theta_max': 0.1, 'q_max': 0.05})
    c.step(_state(13.0, 0.0, 0.0, 0.2), Reference(10.0, 0.1, 0.01), DT)
    v = _internals(c)
    assert v['theta_d'] == 0.1 and v['theta_d_dot'] == 0.0
    assert v['q_d'] == 0.05 and v['q_d_dot'] == 0.0
