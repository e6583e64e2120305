"""Tests of the exogenous heave term, the water current and the sensor noise."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from auv_dive_sim.disturbances import NOISE_BLOCK, NoiseBank, SensorNoise
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig
from auv_dive_sim.remus100 import load_params, rotation_ned_from_body

HOLD = ActuatorCommand(stern_plane=0.0)


@pytest.fixture(scope='module')
def params():
    return load_params()


def test_dfz_grows_depth_exponentially(params):
    # straight, level flight (no roll torque): w = theta = 0 stay zero, so z' = c z exactly
    plant = Plant(dataclasses.replace(params, Kprop=0.0), SimConfig(dfz_gain=0.01))
    plant.step(100.0, HOLD)
    np.testing.assert_allclose(plant.x[2], 10.0 * math.exp(1.0), rtol=1e-9)
    truth, meas = plant.truth(), plant.measure()
    np.testing.assert_allclose(truth['dfz'], 0.01 * plant.x[2], rtol=1e-14)
    np.testing.assert_allclose(meas.z_dot, 0.01 * plant.x[2], rtol=1e-12)


def test_dfz_switched_off(params):
    plant = Plant(dataclasses.replace(params, Kprop=0.0), SimConfig(dfz_enabled=False))
    plant.step(20.0, HOLD)
    assert plant.x[2] == 10.0 and plant.truth()['dfz'] == 0.0


def test_uniform_current_only_shifts_position(params):
    # a constant, irrotational current leaves the motion relative to the water unchanged
    # (Fossen 2011, Property 8.1): same attitude and relative velocity, position + v_c t
    current = (0.1, 0.25, 0.02)
    still = Plant(params, SimConfig(dfz_enabled=False))
    x0 = still.x
    x0[6:9] += np.array(current)  # same initial velocity relative to the water (psi = 0)
    moving = Plant(params, SimConfig(dfz_enabled=False, current_enabled=True,
                                     current_ned=current), x0=x0)
    for plant in (still, moving):
        plant.step(30.0, HOLD)
    a, b = still.x, moving.x
    np.testing.assert_allclose(b[3:6], a[3:6], atol=1e-9)
    rot = rotation_ned_from_body(*b[3:6])
    np.testing.assert_allclose(b[6:9] - rot.T @ np.array(current), a[6:9], atol=1e-9)
    np.testing.assert_allclose(b[9:], a[9:], atol=1e-9)
    np.testing.assert_allclose(b[:3] - a[:3], np.array(current) * 30.0, atol=1e-7)
    # the measured depth rate is over ground: it includes the current's down component
    np.testing.assert_allclose(moving.measure().z_dot - still.measure().z_dot, current[2],
                               atol=1e-9)


def test_sensor_noise_seeded_and_sized(params):
    cfg = SimConfig(noise_enabled=True, noise_seed=7, noise_depth_std=0.02,
                    noise_rate_std=0.003, dfz_enabled=False)
    clean = Plant(params, SimConfig(dfz_enabled=False)).measure()
    samples = [Plant(params, cfg) for _ in range(2)]
    m1, m2 = samples[0].measure(), samples[1].measure()
    np.testing.assert_array_equal(m1.eta, m2.eta)  # same seed, same noise
    plant = samples[0]
    meas = [plant.measure() for _ in range(4000)]
    depth = np.array([m.eta[2] for m in meas]) - clean.eta[2]
    rate = np.array([m.nu[4] for m in meas]) - clean.nu[4]
    np.testing.assert_allclose(depth.std(), 0.02, rtol=0.05)
    np.testing.assert_allclose(rate.std(), 0.003, rtol=0.05)
    assert abs(depth.mean()) < 4 * 0.02 / math.sqrt(4000)
    # the true state is untouched by the noise
    np.testing.assert_array_equal(plant.x, Plant(params, cfg).x)


def _noise(seed):
    return SensorNoise(seed, 0.1, 0.01, 0.002, 0.01, 0.001, 0.005, 0.01)


def test_noise_bank_stream_is_each_vehicles_own():
    """Blocks of draws = one draw per measurement; a vehicle's noise ignores its batch."""
    ref = _noise(5)
    zeros = np.zeros(6)
    expected = [ref.apply(zeros, zeros, 0.0, zeros) for _ in range(NOISE_BLOCK + 10)]
    one = NoiseBank([_noise(5)], batched=False)
    many = NoiseBank([_noise(1), None, _noise(5)], batched=True)
    for e in expected:
        d1, dn = one.next(), many.next()
        np.testing.assert_array_equal(one.eta_std * d1[0:6], e[0])
        np.testing.assert_array_equal(many.eta_std[:, 2] * dn[0:6, 2], e[0])
        np.testing.assert_array_equal(many.nu_std[:, 2] * dn[6:12, 2], e[1])
        assert many.depth_rate_std[2] * dn[12, 2] == e[2]
        np.testing.assert_array_equal(many.acceleration_std[2] * dn[13:19, 2], e[3])
        np.testing.assert_array_equal(dn[:, 1], 0.0)           # no noise source: zero
    with pytest.raises(ValueError, match='one source'):
        NoiseBank([None, None], batched=False)


def test_noise_bank_save_restore_mid_block():
    bank = NoiseBank([_noise(3)], batched=False)
    for _ in range(100):
        bank.next()
    saved = bank.get_state()
    after = [bank.next().copy() for _ in range(300)]     # crosses a block boundary
    other = NoiseBank([_noise(99)], batched=False)
    other.set_state(saved)
    np.testing.assert_array_equal([other.next().copy() for _ in range(300)], after)
