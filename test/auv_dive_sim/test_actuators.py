"""Tests of fins (limit, rate, lag), pitch-torque mapping, speed hold and propeller torque."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from auv_dive_core.backend import batch
from auv_dive_sim.actuators import (fin_advance, fin_lag_factor, fin_pitch_moment, fin_step,
                                    propeller_roll_torque, speed_hold, stern_plane_for_torque)
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig
from auv_dive_sim.remus100 import load_params

LIMIT = math.radians(15.0)
RATE = math.radians(30.0)
DT = 0.01


@pytest.fixture(scope='module')
def params():
    return load_params()


def _run_fin(command, n, rate=RATE, lag=0.1, limit=LIMIT):
    angle, out = 0.0, []
    for _ in range(n):
        angle = fin_step(angle, command, DT, limit, rate, lag)
        out.append(angle)
    return np.array(out)


def test_fin_lag_is_first_order():
    # small step: the rate limit never binds, so the response is 1 - exp(-t/T) exactly
    out = _run_fin(0.01, 100, lag=0.1)
    t = DT * np.arange(1, 101)
    np.testing.assert_allclose(out, 0.01 * (1 - np.exp(-t / 0.1)), rtol=1e-12)


def test_fin_rate_limit():
    out = _run_fin(LIMIT, 200, lag=0.0)
    # without lag the fin slews at the rate limit until it reaches the limit
    n_slew = int(LIMIT / (RATE * DT))
    np.testing.assert_allclose(np.diff(out[:n_slew]), RATE * DT, rtol=1e-12)
    np.testing.assert_allclose(out[-1], LIMIT, rtol=1e-12)
    # with lag the initial (large) move is rate limited too
    lagged = _run_fin(LIMIT, 200, lag=0.1)
    assert np.max(np.diff(np.concatenate([[0.0], lagged]))) <= RATE * DT * (1 + 1e-12)


def test_fin_deflection_limit():
    out = _run_fin(1.0, 300)
    assert np.max(np.abs(out)) <= LIMIT
    np.testing.assert_allclose(out[-1], LIMIT, rtol=1e-9)
    np.testing.assert_allclose(_run_fin(-1.0, 300)[-1], -LIMIT, rtol=1e-9)


def test_torque_to_stern_plane_round_trip(params):
    for tau in (-3.0, 0.5, 2.0):
        ds = stern_plane_for_torque(tau, 1.54, params.Muu_ds, 0.5)
        np.testing.assert_allclose(fin_pitch_moment(ds, 1.54, params.Muu_ds), tau, rtol=1e-14)
    # positive ds pitches nose down (Muu_ds < 0): a nose-up torque needs ds < 0
    assert stern_plane_for_torque(1.0, 1.54, params.Muu_ds, 0.5) < 0.0
    # guarded near u = 0: the floor speed is used
    np.testing.assert_allclose(stern_plane_for_torque(1.0, 0.0, params.Muu_ds, 0.5),
                               1.0 / (params.Muu_ds * 0.25), rtol=1e-14)


def test_speed_hold_feed_forward_and_saturation(params):
    thrust, integral = speed_hold(1.54, 1.54, 0.0, DT, params.Xuu, 30.0, 10.0, 20.0)
    np.testing.assert_allclose(thrust, -params.Xuu * 1.54 ** 2, rtol=1e-14)
    assert integral == 0.0
    thrust, integral = speed_hold(0.0, 3.0, 0.2, DT, params.Xuu, 30.0, 10.0, 20.0)
    assert thrust == 20.0 and integral == 0.2  # saturated: the integral is frozen


def test_propeller_torque_scales_with_thrust(params):
    np.testing.assert_allclose(propeller_roll_torque(params.Xprop, params.Kprop,
                                                     params.Xprop), -0.543, rtol=1e-14)
    np.testing.assert_allclose(propeller_roll_torque(0.5 * params.Xprop, params.Kprop,
                                                     params.Xprop), -0.2715, rtol=1e-14)


def test_plant_holds_commanded_speed(params):
    plant = Plant(dataclasses.replace(params, Kprop=0.0), SimConfig(dfz_enabled=False))
    plant.step(80.0, ActuatorCommand(stern_plane=0.0, speed=1.0))
    np.testing.assert_allclose(plant.x[6], 1.0, atol=2e-3)
    # steady thrust balances the axial drag at the new speed
    np.testing.assert_allclose(plant.inputs[2], -params.Xuu * 1.0, rtol=0.02)


def test_fins_mode_makes_the_torque_within_authority(params):
    plant = Plant(dataclasses.replace(params, Kprop=0.0),
                  SimConfig(actuator_mode='fins', dfz_enabled=False))
    plant.step(1.0, ActuatorCommand(pitch_torque=1.0))
    meas = plant.measure()
    ds_expected = 1.0 / (params.Muu_ds * plant.x[6] ** 2)
    np.testing.assert_allclose(meas.stern_plane, ds_expected, rtol=0.01)
    np.testing.assert_allclose(meas.pitch_torque, 1.0, rtol=0.01)
    np.testing.assert_allclose(plant.inputs[4], 0.0)  # no ideal torque in fins mode


def test_fins_mode_saturates(params):
    plant = Plant(params, SimConfig(actuator_mode='fins', dfz_enabled=False))
    plant.step(3.0, ActuatorCommand(pitch_torque=50.0))
    meas = plant.measure()
    assert meas.stern_plane >= -LIMIT
    np.testing.assert_allclose(meas.stern_plane, -LIMIT, rtol=1e-9)
    u_r = plant.x[6]
    np.testing.assert_allclose(meas.pitch_torque, params.Muu_ds * u_r ** 2 * -LIMIT,
                               rtol=1e-9)


def test_ideal_mode_adds_b_tau_to_q_dot(params):
    cfg = SimConfig(dfz_enabled=False)
    a, b = Plant(params, cfg), Plant(params, cfg)
    a.step(0.01, ActuatorCommand(pitch_torque=0.0))
    b.step(0.01, ActuatorCommand(pitch_torque=2.0))
    assert b.measure().stern_plane == 0.0 and b.measure().pitch_torque == 2.0
    # same state at the start of the step: x(dt) differs by about b tau dt^2 / 2 in q
    dq = b.x[10] - a.x[10]
    np.testing.assert_allclose(dq, params.pitch_gain * 2.0 * 0.01, rtol=0.01)


def test_direct_stern_plane_wins(params):
    plant = Plant(params, SimConfig(actuator_mode='fins', fin_time_constant=0.0,
                                    fin_rate_limit=10.0, dfz_enabled=False))
    plant.step(0.05, ActuatorCommand(pitch_torque=3.0, stern_plane=0.1, rudder=-0.05))
    meas = plant.measure()
    np.testing.assert_allclose([meas.stern_plane, meas.rudder], [0.1, -0.05], rtol=1e-12)


def test_batch_forms_equal_the_float_forms_element_by_element(params):
    """fin_advance / speed_hold / torque -> angle over (n,) arrays = the float calls."""
    xp = batch(5)
    angle = np.array([0.0, 0.1, -0.2, LIMIT, 0.05])
    command = np.array([0.3, 0.1, -1.0, -LIMIT, 0.06])
    limit = np.array([LIMIT, LIMIT, 0.2, LIMIT, 0.1])
    lag = np.array([fin_lag_factor(DT, t) for t in (0.1, 0.0, 0.2, 0.1, 0.05)])
    out = fin_advance(angle, command, limit, RATE * DT, lag, xp)
    for i in range(5):
        assert out[i] == fin_advance(float(angle[i]), float(command[i]), float(limit[i]),
                                     RATE * DT, float(lag[i]))
    assert fin_lag_factor(DT, 0.0) == 1.0
    u_rel = np.array([1.54, 0.0, 1.2, 3.0, 1.5])
    u_cmd = np.array([1.54, 3.0, 1.0, 1.0, -1.0])
    integral = np.array([0.0, 0.2, -0.1, 0.5, 0.0])
    thrust, new = speed_hold(u_rel, u_cmd, integral, DT, params.Xuu, 30.0, 10.0, 20.0, xp)
    for i in range(5):
        t1, n1 = speed_hold(float(u_rel[i]), float(u_cmd[i]), float(integral[i]), DT,
                            params.Xuu, 30.0, 10.0, 20.0)
        assert (thrust[i], new[i]) == (t1, n1)
    assert thrust[1] == 20.0 and new[1] == 0.2          # saturated: integral frozen
    ds = stern_plane_for_torque(np.array([1.0, -2.0]), np.array([1.54, 0.1]), params.Muu_ds,
                                0.5, batch(2))
    assert ds[0] == stern_plane_for_torque(1.0, 1.54, params.Muu_ds, 0.5)
    assert ds[1] == stern_plane_for_torque(-2.0, 0.1, params.Muu_ds, 0.5)
