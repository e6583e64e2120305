"""
Adaptive NN backstepping (paper / robust): closed loops on the 3-state model and
hand-derived single steps of every update law (L_hat, W_hat, rho_hat, d_hat), their
projections and leakage sign, the torque (3.15) and the saturation handling.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.basis import BASIS_NAMES, phi_reference
from auv_dive_control.laws import make_controller
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_sim.scenario import ScenarioConfig, run_scenario
from auv_dive_control.state import VehicleState
from law_state import clip as _clip
from law_state import ints as _ints
from law_state import set_fields as _set
from law_state import set_kin as _set_kin
from auv_dive_sim.diving3 import Diving3Params, derivatives
from auv_dive_sim.remus100 import load_params

P3 = Diving3Params.from_vehicle(load_params())

# robust with the branches of the law before issue 11: Euler steps, the 68-entry basis
# with eta'', the constant speed u0 and torque limit tau_max, no fin model, no learning, no
# envelope barrier. The oracles below test those branches (still reachable by
# configuration); the issue-11 branches have their own oracles in test_robust.py.
LEGACY = {'discretisation': 'euler', 'filter.rate_feedforward': False, 'envelope.rate': 0.0,
          'u0_source': 'param', 'authority': 'fixed', 'tau_max': 3.5,
          'actuator_model': 'ideal', 'basis': 'paper', 'learning.enabled': False,
          'learning.feedforward': 'state', 'learning.period': 0.0,
          'saturation_adaptation': 'freeze', 'adapt.hold_on_clip': False,
          'bias.depth_gamma': 0.0, 'w.max_norm': 50.0}


def _state(t: float, z: float, theta: float, q: float, z_dot: float) -> VehicleState:
    return VehicleState(t, np.array([0.0, 0.0, z, 0.0, theta, 0.0]),
                        np.array([1.54, 0.0, 0.0, 0.0, q, 0.0]), z_dot)


def _rhs(x: list[float], tau: float) -> list[float]:
    """Scalar copy of diving3.derivatives (checked against it below) for long runs."""
    z, th, q = x
    p = P3
    return [-p.u0 * th + p.dfz_gain * z, q,
            p.b * (p.m_qq * q * abs(q) + p.m_uq * p.u0 * q - p.zg_w * math.sin(th) + tau)]


def _long_run(params: dict, duration: float, dt: float, every: int
              ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Close the loop on the 3-state model (RK4 at dt, controller at dt); sample estimates."""
    c = make_controller(params)
    ref = SinusoidReference()
    x = [10.0, 0.0, 0.0]
    names = ['L1', 'L2', 'L3', 'L4', 'L5', 'W_norm', 'e_z']
    idx = [c.internal_names.index(n) for n in names]
    ts, rows = [], []
    h2 = 0.5 * dt
    for k in range(int(duration / dt)):
        t = k * dt
        z_dot = -P3.u0 * x[1] + P3.dfz_gain * x[0]
        tau = c.step(_state(t, x[0], x[1], x[2], z_dot), ref(t), dt)
        k1 = _rhs(x, tau)
        k2 = _rhs([a + h2 * b for a, b in zip(x, k1)], tau)
        k3 = _rhs([a + h2 * b for a, b in zip(x, k2)], tau)
        k4 = _rhs([a + dt * b for a, b in zip(x, k3)], tau)
        x = [a + dt / 6.0 * (b + 2.0 * (c2 + c3) + d)
             for a, b, c2, c3, d in zip(x, k1, k2, k3, k4)]
        if not all(abs(v) < 1e3 for v in x):       # blown up (NaN compares False)
            break
        if k % every == 0:
            ints = c.internals()
            ts.append(t)
            rows.append([ints[i] for i in idx])
    return np.array(ts), np.array(rows), names


def test_scalar_rhs_matches_diving3() -> None:
    for x, tau in (([10.0, 0.2, -0.1], 1.5), ([3.0, -0.4, 0.3], -2.0)):
        np.testing.assert_allclose(_rhs(x, tau), derivatives(0.0, np.array(x), tau, P3),
                                   rtol=1e-14)


@pytest.mark.parametrize('derivs', ['nominal', 'filter'])
def test_paper_tracks_on_3state_model_with_bounded_estimates(derivs: str) -> None:
    cfg = ScenarioConfig(model='diving3', duration=600.0, physics_dt=0.02,
                         actuator_mode='ideal')
    log = run_scenario(make_controller({'law': 'paper', 'derivatives': derivs}), cfg)
    late = log['t'] >= 100.0
    rms = float(np.sqrt(np.mean(log['e_z'][late] ** 2)))
    assert log.meta['stopped_at'] is None
    assert rms < 0.10, rms                      # measured 0.072 (nominal), 0.09 (filter)
    for n in ('L1', 'L2', 'L3', 'L4', 'L5'):
        est = log.internal(n)
        assert np.all(np.isfinite(est)) and np.all(est >= 0.0) and est.max() < 10.0
    assert log.internal('W_norm').max() < 10.0


@pytest.mark.slow
def test_leakage_sign_settle_versus_exponential_growth() -> None:
    """11 h on the 3-state model with (4.3): minus leakage settles, the printed '+alpha'
    grows like exp(alpha gamma t) (alpha gamma = Gamma1 Gamma2 = 1e-4 1/s) and blows up."""
    rate = 0.005 * 0.02
    end = 4.0e4
    t, est, _ = _long_run({'law': 'paper', 'adapt.leakage_sign': -1}, end, 0.2, 400)
    assert t[-1] > end - 100.0 and np.all(np.isfinite(est))
    i1, i2 = np.searchsorted(t, [0.5 * end, t[-1]])
    slope_c = np.log(est[i2, :6] / est[i1, :6]) / (t[i2] - t[i1])
    assert np.all(np.abs(slope_c) < 0.1 * rate), slope_c          # settled
    assert est[:, :6].max() < 10.0
    late_e = est[t > 1000.0, 6]
    assert np.sqrt(np.mean(late_e ** 2)) < 0.1
    t, est, _ = _long_run({'law': 'paper', 'adapt.leakage_sign': 1}, end, 0.2, 400)
    j1, j2 = np.searchsorted(t, [3.0e3, 1.0e4])
    slope_p = np.log(est[j2, :6] / est[j1, :6]) / (t[j2] - t[j1])
    # every estimate grows at about alpha gamma (a little faster: the regressors add)
    assert np.all(slope_p > 0.8 * rate) and np.all(slope_p < 3.0 * rate), slope_p
    # ... until the loop blows up (spec: after ~4e4 s at 50 Hz; earlier at this 5 Hz step,
    # where the growing L3, L5 gains reach the discrete-time stability limit sooner)
    assert t[-1] < end - 100.0


def test_nominal_theta_d_dot_matches_finite_difference() -> None:
    """Analytic theta_d' (measured z') against the numerical derivative of theta_d."""
    cfg = ScenarioConfig(model='diving3', duration=200.0, physics_dt=0.01,
                         actuator_mode='ideal')
    log = run_scenario(make_controller({'law': 'paper'}), cfg)
    t = log['t']
    th_d = log['theta_d']
    fd = np.gradient(th_d, t)
    sel = t > 20.0
    err = fd[sel] - log.internal('theta_d_dot')[sel]
    scale = np.sqrt(np.mean(log.internal('theta_d_dot')[sel] ** 2))
    assert np.sqrt(np.mean(err ** 2)) < 0.02 * scale
    # q_d' similarly (nominal z'' = -u0 q is exact here up to dfz' = 0.01 z')
    fdq = np.gradient(log['q_d'], t)
    errq = fdq[sel] - log.internal('q_d_dot')[sel]
    scaleq = np.sqrt(np.mean(log.internal('q_d_dot')[sel] ** 2))
    assert np.sqrt(np.mean(errq ** 2)) < 0.1 * scaleq


# -- hand-derived single steps (control-law.md; nothing below calls the law's helpers) --

DT = 0.02
U0 = 1.54


def _vs(z: float, theta: float, q: float, z_dot: float = 0.0, *, nu: list[float] | None = None,
        roll: float = 0.0, tau_achieved: float | None = None) -> VehicleState:
    body = np.array(nu if nu is not None else [U0, 0.0, 0.0, 0.0, q, 0.0], dtype=float)
    body[4] = q
    return VehicleState(0.0, np.array([0.0, 0.0, z, roll, theta, 0.0]), body, z_dot,
                        tau_achieved)


@pytest.mark.parametrize('sign', [-1, 1])
def test_L_updates_and_the_leakage_sign_by_hand(sign: int) -> None:  # noqa: N802
    """L_i' = gamma_i [regressor_i + sign alpha_i (L_i - L_i0)]; sign -1 = erratum 3."""
    g = [0.2, 0.3, 0.4, 0.5, 0.6]
    a = [0.5, 0.6, 0.7, 0.8, 0.9]
    l0 = 0.1
    c = make_controller({'law': 'paper', 'derivatives': 'filter', 'adapt.gamma': g,
                         'adapt.alpha': a, 'adapt.L0': [l0] * 5, 'adapt.leakage_sign': sign})
    L = [0.4, 0.3, 0.2, 0.5, 0.6]                                    # noqa: N806
    _set(c, L_hat=tuple(L))
    # first step: filters start at their inputs, q_c' = 0, v = e (no compensation)
    c.step(_vs(10.3, 0.05, 0.04, 0.1), Reference(10.0, 0.2, 0.0), DT)
    e_z = 0.3
    s1 = math.tanh(e_z)
    th_c = (-0.2 + (2.0 + L[0]) * e_z + L[1] * s1) / U0                # (3.4)
    q_c = U0 * e_z - 3.0 * (0.05 - th_c)                              # (3.9)
    e_q = 0.04 - q_c
    reg = [e_z * e_z, e_z * s1, 0.5 * e_q * e_q, 0.0, e_q * math.tanh(e_q)]
    new = [L[i] + DT * g[i] * (reg[i] + sign * a[i] * (L[i] - l0)) for i in range(5)]
    v = _ints(c)
    np.testing.assert_allclose([v[f'L{i}'] for i in range(1, 6)], new, rtol=1e-13)
    # second step: q_c' != 0 drives L4 (erratum 4: L4 pairs with q_d' tanh(e_q q_d'/s2))
    c.step(_vs(10.28, 0.06, 0.05, 0.1), Reference(10.004, 0.2, 0.0), DT)
    v = _ints(c)
    e_z, e_q, qcd = v['e_z'], v['e_q'], v['q_d_dot']
    assert abs(qcd) > 0.1
    s1 = math.tanh(e_z)
    reg = [e_z * e_z, e_z * s1, 0.5 * e_q * e_q, e_q * qcd * math.tanh(e_q * qcd),
           e_q * math.tanh(e_q)]
    new = [new[i] + DT * g[i] * (reg[i] + sign * a[i] * (new[i] - l0)) for i in range(5)]
    np.testing.assert_allclose([v[f'L{i}'] for i in range(1, 6)], new, rtol=1e-13)


def _random_state(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 0.02, 68), rng.normal(0.0, 0.1, 6)


_NU = [1.5, 0.02, 0.05, 0.01, 0.03, 0.015]


@pytest.mark.parametrize('sign', [-1, 1])
def test_weight_update_is_driven_by_v_q_with_leakage_gamma2(sign: int) -> None:
    """W' = Gamma1 [v_q phi + sign Gamma2 (W - W0)], v_q = e_q - xi_q (3.17)."""
    w0, g1, g2 = 0.01, 0.5, 0.3
    c = make_controller({'law': 'robust', **LEGACY, 'saturation_adaptation': 'none',
                         'projection': False, 'w.init': w0, 'w.gamma': g1, 'w.leak': g2,
                         'adapt.leakage_sign': sign, 'z_filter.enabled': False,
                         'bias.gamma': 0.0})
    dw, nu_dot = _random_state(1)
    w = w0 + dw
    _set(c, W_hat=w, nu_dot=nu_dot)
    _set_kin(c, xi_q=0.07)
    s = _vs(10.2, 0.1, 0.03, 0.05, nu=_NU, roll=0.05)
    c.step(s, Reference(10.0, 0.2, 0.0), DT)
    v = _ints(c)
    phi = phi_reference(0.05, 0.1, s.nu, nu_dot)       # first step: eta'' estimate as held
    np.testing.assert_allclose(v['W_phi'], w @ phi, rtol=1e-12)
    v_q = v['e_q'] - 0.07
    expect = w + DT * g1 * (v_q * phi + sign * g2 * (w - w0))
    np.testing.assert_allclose(c.state.W_hat, expect, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(v['W_norm'], np.linalg.norm(expect), rtol=1e-13)
    np.testing.assert_allclose(v['W[u*q]'], expect[BASIS_NAMES.index('u*q')], rtol=1e-13)


def test_weight_and_L_projection_by_hand() -> None:
    """||W - W0|| <= w.max_norm by radial scaling; every L_hat clipped to [0, L_max]."""
    w0, g1, w_max, l_max = 0.01, 2.0, 0.001, 0.3
    c = make_controller({'law': 'robust', **LEGACY, 'saturation_adaptation': 'none', 'w.init': w0,
                         'w.gamma': g1, 'w.max_norm': w_max, 'adapt.L_max': l_max,
                         'z_filter.enabled': False, 'bias.gamma': 0.0})
    _, nu_dot = _random_state(2)
    _set(c, nu_dot=nu_dot, L_hat=(0.2999, 0.1, 0.1, 0.5, 0.1))
    s = _vs(10.4, 0.1, 0.03, 0.05, nu=_NU)
    c.step(s, Reference(10.0, 0.1, 0.0), DT)
    v = _ints(c)
    phi = phi_reference(0.0, 0.1, s.nu, nu_dot)
    cand = DT * g1 * v['e_q'] * phi                  # W = W0 before, v_q = e_q here
    assert np.linalg.norm(cand) > 2.0 * w_max        # the projection acts
    expect = w0 + cand * (w_max / np.linalg.norm(cand))
    np.testing.assert_allclose(c.state.W_hat, expect, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c.state.W_hat - w0), w_max, rtol=1e-12)
    l1_cand = 0.2999 + DT * 0.05 * (0.4 * 0.4 - 0.05 * 0.2999)       # robust gamma1, alpha1
    assert l1_cand > l_max
    assert v['L1'] == l_max and v['L4'] == l_max      # above the bound: clipped
    # lower bound: the printed '+alpha' pushes L_hat below L0 = 0.5, below zero
    c = make_controller({'law': 'robust', **LEGACY, 'adapt.leakage_sign': 1,
                         'adapt.alpha': [5.0] * 5,
                         'adapt.L0': [0.5] * 5, 'z_filter.enabled': False})
    _set(c, L_hat=(0.0,) * 5)
    c.step(_vs(10.2, 0.05, 0.01, 0.0), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert 0.0 + DT * 0.05 * (0.2 * 0.2 + 5.0 * (0.0 - 0.5)) < 0.0
    assert [v[f'L{i}'] for i in range(1, 6)] == [0.0] * 5


def _rho_controller(**over) -> object:
    c = make_controller({'law': 'robust', **LEGACY, 'saturation_adaptation': 'none',
                         'z_filter.enabled': False, 'bias.gamma': 0.0, **over})
    _set(c, rho_hat=9.0, nu_prev=np.array(_NU))
    _set_kin(c, init=True, th_c=0.05, th_c_dot=0.01, q_c=0.02, q_c_dot=0.3, xi_q=0.04)
    return c


def test_rho_update_sign_and_projection_by_hand() -> None:
    """rho_hat' = -gamma_rho [v_q q_d' + alpha_rho (rho_hat - rho0)], projected on [min, max]."""
    c = _rho_controller()
    c.step(_vs(10.1, 0.06, 0.05, 0.0, nu=_NU), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    v_q, qcd = v['e_q'] - 0.04, v['q_d_dot']
    assert abs(v_q * qcd) > 1e-3
    np.testing.assert_allclose(v['rho_hat'],
                               9.0 - DT * 0.5 * (v_q * qcd + 0.05 * (9.0 - 8.33)), rtol=1e-13)
    c = _rho_controller(**{'rho.min': 8.95, 'rho.max': 9.05, 'rho.init': 9.0,
                           'rho.gamma': 500.0})
    c.step(_vs(10.1, 0.06, 0.05, 0.0, nu=_NU), Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    v_q, qcd = v['e_q'] - 0.04, v['q_d_dot']
    cand = 9.0 - DT * 500.0 * (v_q * qcd + 0.05 * (9.0 - 9.0))
    assert not 8.95 <= cand <= 9.05                  # the projection acts
    assert v['rho_hat'] == _clip(cand, 8.95, 9.05)


@pytest.mark.parametrize('gain_term', ['L4', 'rho'])
def test_torque_formula_315_with_the_gain_term_by_hand(gain_term: str) -> None:
    """tau = -k3 e_q - v_theta - W^T phi - L3 e_q / 2 - [L4 q_d' tanh(e_q q_d'/s2) | -rho q_d']
    - L5 tanh(e_q/s3); phi on the filtered backward difference of nu (eta'')."""
    k3, s2, s3, accel_tau = 20.0, 0.7, 0.8, 0.1
    c = make_controller({'law': 'robust', **LEGACY, 'gain_term': gain_term, 'sigma2': s2,
                         'sigma3': s3,
                         'tau_max': 1000.0, 'z_filter.enabled': False})
    w, nu_dot = _random_state(3)
    nu_prev = np.array(_NU) - 0.01
    L = (0.3, 0.2, 0.4, 0.6, 0.5)                                    # noqa: N806
    _set(c, W_hat=w, nu_dot=nu_dot, nu_prev=nu_prev, L_hat=L, rho_hat=9.5)
    _set_kin(c, init=True, th_c=0.05, th_c_dot=0.01, q_c=0.02, q_c_dot=0.3, xi_th=0.02,
             xi_q=0.01, xi_z=0.005)
    s = _vs(10.1, 0.06, 0.05, 0.0, nu=_NU, roll=0.03)
    tau = c.step(s, Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    a = DT / (accel_tau + DT)
    nu_dot_new = nu_dot + a * ((s.nu - nu_prev) / DT - nu_dot)
    np.testing.assert_allclose(c.state.nu_dot, nu_dot_new, rtol=1e-13)
    w_phi = w @ phi_reference(0.03, 0.06, s.nu, nu_dot_new)
    e_q, qcd, v_th = v['e_q'], v['q_d_dot'], v['e_theta'] - 0.02
    gain = 9.5 * qcd if gain_term == 'rho' else -L[3] * qcd * math.tanh(e_q * qcd / s2)
    expect = -k3 * e_q - v_th - w_phi - 0.5 * L[2] * e_q + gain - L[4] * math.tanh(e_q / s3)
    np.testing.assert_allclose(v['W_phi'], w_phi, rtol=1e-12)
    np.testing.assert_allclose(v['tau_raw'], expect, rtol=1e-12)
    assert tau == v['tau_cmd'] == v['tau_raw']
    assert abs(gain) > 1e-3                              # the gain term matters here


@pytest.mark.parametrize('case', ['inside', 'held', 'inward', 'bound', 'compensated'])
def test_heave_bias_estimate_and_its_anti_windup_by_hand(case: str) -> None:
    """d_hat' = gamma_d [v_z - alpha_d (d_hat - d0)] held while theta_d0 is clipped and
    d_hat' pushes it further out, also with compensated errors (issue 11: the anti-windup
    was skipped there before, which let d_hat sit at its bound on raw dives);
    |d_hat| <= bias.max."""
    gd, ad, d0, dmax, th_max, k1 = 0.5, 0.2, 0.05, 0.3, 0.6, 0.45
    d, e_z = 0.1, 0.2
    if case == 'held':
        e_z = 3.0
    elif case == 'inward':
        d0, ad, d, e_z = -0.3, 10.0, 0.3, 2.0
    elif case == 'bound':
        d, e_z = 0.299, 0.4
    c = make_controller({'law': 'robust', **LEGACY, 'compensated': case == 'compensated',
                         'z_filter.enabled': False, 'saturation_adaptation': 'none',
                         'bias.gamma': gd, 'bias.alpha': ad, 'bias.init': d0,
                         'bias.max': dmax})
    _set(c, d_hat=d)
    if case == 'compensated':
        e_z = 3.0
    c.step(_vs(10.0 + e_z, 0.0, 0.0, 0.0), Reference(10.0, 0.1, 0.0), DT)
    v = _ints(c)
    theta_d0 = (-0.1 + k1 * e_z + 0.0 + d) / U0          # (3.4) + d_hat, L_hat = 0
    dd = gd * (e_z - ad * (d - d0))
    moving = abs(theta_d0) <= th_max or dd * theta_d0 < 0.0
    assert moving == (case not in ('held', 'compensated'))
    assert (case in ('inside', 'bound')) == (abs(theta_d0) <= th_max)
    expect = _clip(d + DT * dd, -dmax, dmax) if moving else d
    if case == 'bound':
        assert d + DT * dd > dmax and expect == dmax
    np.testing.assert_allclose(v['d_hat'], expect, rtol=1e-14)
    np.testing.assert_allclose(v['theta_d'], _clip(theta_d0, -th_max, th_max), rtol=1e-13)


_ESTIMATES = ('L_hat', 'rho_hat', 'W_hat', 'd_hat')


def _estimates(c) -> list:
    return [np.array(getattr(c.state, f), dtype=float) for f in _ESTIMATES]


def _prepared(mode: str):
    c = make_controller({'law': 'robust', **LEGACY, 'saturation_adaptation': mode})
    w, nu_dot = _random_state(4)
    _set(c, W_hat=w, nu_dot=nu_dot, L_hat=(0.3, 0.2, 0.4, 0.6, 0.5), rho_hat=9.0, d_hat=0.1)
    return c


_SATURATING = _vs(11.0, -0.3, 1.0, 0.0)          # e_q about 0.8 rad/s: |tau| >> tau_max
_GENTLE = _vs(10.05, 0.1, 0.08, 0.0)


@pytest.mark.parametrize('mode', ['none', 'freeze', 'compensate'])
def test_saturation_adaptation_modes(mode: str) -> None:
    """freeze: no estimate moves while |tau_raw| > tau_max; none/compensate: they do."""
    c = _prepared(mode)
    before = _estimates(c)
    c.step(_SATURATING, Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['saturated'] == 1.0 and abs(v['tau_raw']) > 3.5 and abs(v['tau_cmd']) == 3.5
    after = _estimates(c)
    moved = [not np.array_equal(x, y) for x, y in zip(before, after)]
    if mode == 'freeze':
        assert v['adapting'] == 0.0 and not any(moved)
    else:
        # L, rho, W move; d_hat holds: theta_d0 (0.68 rad) is clipped at 0.6 and its
        # update would push it further out (the anti-windup, also when compensated)
        assert v['adapting'] == 1.0 and v['theta_clipped'] == 1.0
        assert moved == [True, True, True, False], moved
    if mode == 'compensate':                       # the deficit drives xi_q
        c.step(_GENTLE, Reference(10.0, 0.0, 0.0), DT)
        np.testing.assert_allclose(_ints(c)['xi_q'],
                                   DT * (v['tau_cmd'] - v['tau_raw']) / 8.33, rtol=1e-13)
    # not saturated: every mode adapts
    c = _prepared(mode)
    before = _estimates(c)
    c.step(_GENTLE, Reference(10.0, 0.0, 0.0), DT)
    v = _ints(c)
    assert v['saturated'] == 0.0 and v['adapting'] == 1.0
    assert all(not np.array_equal(x, y) for x, y in zip(before, _estimates(c)))


def test_freeze_holds_every_estimate_filters_keep_running() -> None:
    c = _prepared('none')
    c.freeze(True)
    before, kin = _estimates(c), c.state.kin
    for _ in range(3):
        c.step(_GENTLE, Reference(10.0, 0.1, 0.0), DT)
    assert all(np.array_equal(x, y) for x, y in zip(before, _estimates(c)))
    assert c.state.kin != kin and _ints(c)['adapting'] == 0.0
    c.freeze(False)
    c.step(_GENTLE, Reference(10.0, 0.1, 0.0), DT)
    assert not np.array_equal(before[0], _estimates(c)[0])


@pytest.mark.parametrize('law', ['paper', 'robust'])
def test_internals_are_consistent(law: str) -> None:
    """e = measured - filtered command, tau_cmd = clip(tau_raw), W_phi with the kron basis."""
    c = make_controller({'law': law, **(LEGACY if law == 'robust' else {})})
    rng = np.random.default_rng(0)
    ref = SinusoidReference()
    for k in range(60):
        s = VehicleState(0.02 * k, np.array([0.0, 0.0, 10.0 + 0.5 * rng.normal(),
                                             0.05 * rng.normal(), 0.3 * rng.normal(), 0.1]),
                         np.array([1.5, 0.01, 0.05 * rng.normal(), 0.01, 0.1 * rng.normal(),
                                   0.02]), 0.2 * rng.normal(), 0.3 * rng.normal())
        r = ref(0.02 * k)
        before = c.state
        tau = c.step(s, r, 0.02)
        v = _ints(c)
        assert v['e_z'] == s.eta[2] - r.z_d
        np.testing.assert_allclose(v['e_theta'], s.eta[4] - v['theta_d'], atol=1e-15)
        np.testing.assert_allclose(v['e_q'], s.nu[4] - v['q_d'], atol=1e-15)
        lim = c.params['tau_max']
        assert tau == v['tau_cmd'] == min(max(v['tau_raw'], -lim), lim)
        assert v['saturated'] == float(abs(v['tau_raw']) > lim)
        nu_dot = before.nu_dot
        if before.kin.init:
            a = 0.02 / (c.params['accel_tau'] + 0.02)
            nu_dot = nu_dot + a * ((s.nu - before.nu_prev) / 0.02 - nu_dot)
        phi = phi_reference(s.eta[3], s.eta[4], s.nu, nu_dot)
        np.testing.assert_allclose(v['W_phi'], before.W_hat @ phi, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(v['W_norm'], np.linalg.norm(c.state.W_hat), rtol=1e-12)
