"""Adaptive backstepping (paper / robust) on the paper's 3-state model."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.basis import phi_reference
from auv_dive_control.laws import make_controller
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_sim.scenario import ScenarioConfig, run_scenario
from auv_dive_control.state import VehicleState
from auv_dive_sim.diving3 import Diving3Params, derivatives
from auv_dive_sim.remus100 import load_params

P3 = Diving3Params.from_vehicle(load_params())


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


def _step_controller(params: dict, n: int, seed: int = 0):
    c = make_controller(params)
    rng = np.random.default_rng(seed)
    ref = SinusoidReference()
    states = []
    for k in range(n):
        t = 0.02 * k
        s = VehicleState(t, np.array([0.0, 0.0, 10.0 + 0.5 * rng.normal(), 0.05 * rng.normal(),
                                      0.3 * rng.normal(), 0.1]),
                         np.array([1.5, 0.01, 0.05 * rng.normal(), 0.01, 0.1 * rng.normal(),
                                   0.02]), 0.2 * rng.normal(), 0.3 * rng.normal())
        states.append((s, ref(t)))
    return c, states


@pytest.mark.parametrize('law', ['paper', 'robust'])
def test_save_restore_round_trip_is_exact(law: str) -> None:
    c, states = _step_controller({'law': law, 'saturation_adaptation': 'compensate'}, 400)
    for s, r in states[:200]:
        c.step(s, r, 0.02)
    saved = c.get_state()
    out1 = [(c.step(s, r, 0.02), c.internals().tolist()) for s, r in states[200:]]
    fresh = make_controller({'law': law, 'saturation_adaptation': 'compensate'})
    fresh.set_state(saved)
    out2 = [(fresh.step(s, r, 0.02), fresh.internals().tolist()) for s, r in states[200:]]
    assert out1 == out2
    # reset returns to the initial estimates
    c.reset()
    st = c.get_state()
    assert np.all(st['W_hat'] == 0.0) and np.all(st['L_hat'] == 0.0)


def test_freeze_stops_adaptation_only() -> None:
    c, states = _step_controller({'law': 'robust'}, 100)
    for s, r in states[:50]:
        c.step(s, r, 0.02)
    c.freeze(True)
    before = c.get_state()
    for s, r in states[50:]:
        c.step(s, r, 0.02)
    after = c.get_state()
    np.testing.assert_array_equal(before['W_hat'], after['W_hat'])
    np.testing.assert_array_equal(before['L_hat'], after['L_hat'])
    assert before['rho'] == after['rho'] and before['th_c'] != after['th_c']
    assert c.internals()[c.internal_names.index('adapting')] == 0.0


@pytest.mark.parametrize('law', ['paper', 'robust'])
def test_internals_are_consistent(law: str) -> None:
    c, states = _step_controller({'law': law}, 60)
    names = c.internal_names
    for s, r in states:
        st_before = c.get_state()
        nu_dot_est = st_before['nu_dot'].copy()
        nu_prev = st_before['nu_prev']
        tau = c.step(s, r, 0.02)
        v = dict(zip(names, c.internals()))
        assert v['e_z'] == s.eta[2] - r.z_d
        np.testing.assert_allclose(v['e_theta'], s.eta[4] - v['theta_d'], atol=1e-15)
        np.testing.assert_allclose(v['e_q'], s.nu[4] - v['q_d'], atol=1e-15)
        lim = c.params['tau_max']
        assert tau == v['tau_cmd'] == min(max(v['tau_raw'], -lim), lim)
        assert v['saturated'] == float(abs(v['tau_raw']) > lim)
        # W_phi uses the pre-update weights and phi from the delayed acceleration
        if st_before['init']:
            a = 0.02 / (c.params['accel_tau'] + 0.02)
            nu_dot_est = nu_dot_est + a * ((s.nu - nu_prev) / 0.02 - nu_dot_est)
        phi = phi_reference(s.eta[3], s.eta[4], s.nu, nu_dot_est)
        np.testing.assert_allclose(v['W_phi'], st_before['W_hat'] @ phi, rtol=1e-12,
                                   atol=1e-15)
        w_after = c.get_state()['W_hat']
        np.testing.assert_allclose(v['W_norm'], np.linalg.norm(w_after), rtol=1e-12)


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


def test_torque_formula_first_step_by_hand() -> None:
    """(3.4), (3.9), (3.15) at the first step (W = 0, L_hat = L0, no history)."""
    c = make_controller({'law': 'paper', 'adapt.L0': [0.1, 0.2, 0.3, 0.4, 0.5]})
    z, th, q, zdot = 10.5, 0.1, 0.02, -0.1
    ref = Reference(10.0, 0.3, 0.01)
    tau = c.step(_state(0.0, z, th, q, zdot), ref, 0.02)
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
    ez_dd = -u0 * q - 0.01
    s1dd = (1 - s1 * s1) * (ez_dd - 2 * s1 * ez_dot ** 2)
    th_d_dd = (0.0 + 2 * dl1 * ez_dot + (k1 + l1) * ez_dd + 2 * dl2 * s1d + l2 * s1dd) / u0
    e_th = th - th_d
    q_d = u0 * e_z - k2 * e_th + th_d_dot
    q_d_dot = u0 * ez_dot - k2 * (q - th_d_dot) + th_d_dd
    e_q = q - q_d
    expect = (-k3 * e_q - e_th - 0.0 - 0.5 * l3 * e_q
              - l4 * q_d_dot * math.tanh(e_q * q_d_dot) - l5 * math.tanh(e_q))
    np.testing.assert_allclose(tau, expect, rtol=1e-13)
