"""Successive-loop PID baseline."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_control.laws import make_controller
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState


# shipped gains (retuned in issue 11: kd_theta 25 -> 40, ki_z 0.05 -> 0.1) and the torque
# limit from the speed: 0.92 |M_delta| u^2 delta_max at u = u_nominal = 1.54 m/s
KI_Z, KD_TH = 0.1, 40.0
TAU_LIM = 0.92 * 6.15 * 1.54 ** 2 * math.radians(15.0)


def _s(z: float, theta: float, q: float, z_dot: float) -> VehicleState:
    return VehicleState(0.0, np.array([0.0, 0.0, z, 0.0, theta, 0.0]),
                        np.array([1.54, 0.0, 0.0, 0.0, q, 0.0]), z_dot)


def test_first_step_by_hand_and_feedforward_switch() -> None:
    c = make_controller({'law': 'pid'})
    ref = Reference(10.0, 0.3, 0.0)
    tau = c.step(_s(10.2, 0.05, 0.01, 0.1), ref, 0.02)
    theta_d = -0.3 / 1.54 + 1.0 * 0.2 + 1.0 * (0.1 - 0.3)        # ff + kp e_z + kd e_z'
    expect = -(40.0 * (0.05 - theta_d) + KD_TH * 0.01)
    np.testing.assert_allclose(c.internals()[c.internal_names.index('theta_d')], theta_d,
                               rtol=1e-14)
    np.testing.assert_allclose(tau, min(max(expect, -TAU_LIM), TAU_LIM), rtol=1e-14)
    c2 = make_controller({'law': 'pid', 'feedforward': False})
    c2.step(_s(10.0, 0.0, 0.0, 0.3), ref, 0.02)
    assert c2.internals()[c2.internal_names.index('theta_d')] == 0.0


def test_speed_schedule_and_authority_at_2_m_s_by_hand() -> None:
    """u = 2 m/s (measured; the speed filter starts on it): theta_d = -z_d'/u +
    (u_nominal/u)(kp e_z + kd e_z'), torque limit 0.92 |M_delta| u^2 delta_max."""
    c = make_controller({'law': 'pid'})
    s = VehicleState(0.0, np.array([0.0, 0.0, 10.2, 0.0, 0.05, 0.0]),
                     np.array([2.0, 0.0, 0.0, 0.0, 0.01, 0.0]), 0.2)
    c.step(s, Reference(10.0, 0.3, 0.0), 0.02)
    v = dict(zip(c.internal_names, c.internals().tolist()))
    theta_d = -0.3 / 2.0 + (1.54 / 2.0) * (1.0 * 0.2 + 1.0 * (0.2 - 0.3))
    assert abs(theta_d + 0.15) > 0.05                 # the scheduled term matters
    assert v['theta_d'] == pytest.approx(theta_d, rel=1e-14)
    assert v['u0'] == 2.0
    assert v['tau_limit'] == pytest.approx(0.92 * 6.15 * 4.0 * math.radians(15.0), rel=1e-14)


def test_anti_windup_holds_integrators_under_saturation() -> None:
    c = make_controller({'law': 'pid'})
    ref = Reference(10.0, 0.0, 0.0)
    names = c.internal_names
    for _ in range(5000):        # 100 s stuck 5 m too deep, pitched nose down: saturates
        tau = c.step(_s(15.0, -0.5, 0.0, 0.0), ref, 0.02)
    v = dict(zip(names, c.internals()))
    np.testing.assert_allclose([tau, v['tau_limit']], TAU_LIM, rtol=1e-14)
    assert tau == v['tau_limit'] and v['saturated'] == 1.0 and v['theta_saturated'] == 1.0
    # integrators froze instead of growing for 100 s
    assert abs(v['I_z']) * KI_Z <= 0.3 + 1e-12 and v['I_z'] < 1.0
    assert abs(v['I_theta']) * 5.0 <= 3.0 + 1e-12
    # no wound-up integrator is left: at zero depth error and on the new pitch command
    # only the (clamped) pitch integrator acts, and it is within its clamp
    theta_new = KI_Z * v['I_z']
    tau = c.step(_s(10.0, theta_new, 0.0, 0.0), ref, 0.02)
    assert abs(tau) <= 3.0 + 1e-9


def test_state_round_trip() -> None:
    c = make_controller({'law': 'pid'})
    ref = Reference(10.0, 0.0, 0.0)
    for k in range(10):
        c.step(_s(10.5, 0.01 * k, 0.0, 0.0), ref, 0.02)
    st = c.get_state()
    a = [c.step(_s(10.4, 0.1, 0.01, 0.0), ref, 0.02) for _ in range(5)]
    c.set_state(st)
    assert [c.step(_s(10.4, 0.1, 0.01, 0.0), ref, 0.02) for _ in range(5)] == a


@pytest.mark.slow
def test_depth_filter_rejects_twice_the_default_sensor_noise() -> None:
    """2x the simulator's default noise (depth 0.02 m): the filtered PID stays accurate."""
    from pathlib import Path

    from auv_dive_control.metrics import compute_metrics
    from auv_dive_control.params import load_params_file, validate
    from auv_dive_sim.scenario import load_scenario, run_scenario
    from auv_dive_sim.plant import SimConfig
    config = Path(__file__).resolve().parents[3] / 'config'
    cfg = load_scenario(config / 'scenario_paper.yaml').replace(duration=200.0,
                                                                physics_dt=0.02)
    d = SimConfig()
    twice = {k: 2.0 * getattr(d, k) for k in (
        'noise_position_std', 'noise_depth_std', 'noise_attitude_std', 'noise_velocity_std',
        'noise_rate_std', 'noise_depth_rate_std', 'noise_acceleration_std')}
    cfg = cfg.replace(sim={**dict(cfg.sim), 'noise_enabled': True, 'noise_seed': 3, **twice})
    rms = {}
    for on in (True, False):
        p = load_params_file(config / 'controller_pid.yaml')
        p['z_filter.enabled'] = on
        rms[on] = compute_metrics(run_scenario(make_controller(validate(p)), cfg))['rms_e_z']
    assert rms[True] < 0.12, rms             # measured 0.090 m
    # with kd_theta 25 the unfiltered PID chattered into a limit cycle here (0.4 m); the
    # retuned pid (kd_theta 40, issue 11) no longer does (0.088 m): the filter costs ~2 mm
    assert rms[False] < 0.12, rms


def _ints(c) -> dict[str, float]:
    return dict(zip(c.internal_names, c.internals().tolist()))


def test_depth_integrator_clamp_by_hand() -> None:
    """I_z' = e_z, clamped at int_z_max / ki_z (contribution <= int_z_max), unsaturated."""
    c = make_controller({'law': 'pid'})
    ref = Reference(10.0, 0.0, 0.0)
    i_z, lim = 0.0, 0.3 / KI_Z
    for k in range(3500):
        theta_d = 1.0 * 0.1 + KI_Z * i_z                 # kp_z e_z + ki_z I_z (no rates)
        c.step(_s(10.1, theta_d, 0.0, 0.0), ref, 0.02)
        v = _ints(c)
        np.testing.assert_allclose(v['theta_d'], theta_d, rtol=1e-12, err_msg=str(k))
        i_z = min(i_z + 0.02 * 0.1, lim)
        np.testing.assert_allclose(v['I_z'], i_z, rtol=1e-12)
        assert v['saturated'] == v['theta_saturated'] == 0.0
    assert v['I_z'] == lim


def test_pitch_integrator_clamp_by_hand() -> None:
    """I_theta' = e_theta, clamped at int_theta_max / ki_theta; tau = -(kp e + ki I + kd q)."""
    c = make_controller({'law': 'pid'})
    ref = Reference(10.0, 0.0, 0.0)
    i_th, lim = 0.0, 3.0 / 5.0
    for _ in range(6500):
        tau = c.step(_s(10.0, 0.005, 0.005, 0.0), ref, 0.02)
        np.testing.assert_allclose(tau, -(40.0 * 0.005 + 5.0 * i_th + KD_TH * 0.005),
                                   rtol=1e-12)
        i_th = min(i_th + 0.02 * 0.005, lim)
    assert _ints(c)['I_theta'] == lim


def test_conditional_integration_holds_only_outward() -> None:
    """theta_d saturated: I_z holds if e_z pushes further out, integrates if it pulls back."""
    ref = Reference(10.0, 0.0, 0.0)
    c = make_controller({'law': 'pid'})
    snap = c.get_state()
    c.set_state(snap._replace(state=snap.state._replace(I_z=2.5)))
    c.step(_s(10.5, 0.0, 0.0, 0.0), ref, 0.02)          # theta_raw = 0.5 + 0.25 > 0.6
    v = _ints(c)
    assert v['theta_saturated'] == 1.0 and v['I_z'] == 2.5
    c.set_state(snap._replace(state=snap.state._replace(I_z=2.5)))
    c.step(_s(9.95, 0.0, 0.0, 0.5), ref, 0.02)          # -0.05 + 0.25 + 0.5 = 0.7 > 0.6
    v = _ints(c)
    assert v['theta_saturated'] == 1.0
    np.testing.assert_allclose(v['I_z'], 2.5 - 0.02 * 0.05, rtol=1e-14)
