"""Tests of SimConfig, the Plant's stepping/state/outputs and the paper's steady turn."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import config_path
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig
from auv_dive_sim.remus100 import load_params

FINS_ZERO = ActuatorCommand(stern_plane=0.0, rudder=0.0, speed=1.54)


@pytest.fixture(scope='module')
def params():
    return load_params()


def test_simulator_yaml_is_the_defaults():
    cfg = SimConfig.from_yaml(config_path('simulator.yaml'))
    assert cfg == SimConfig()
    assert set(yaml.safe_load(config_path('simulator.yaml').read_text())
               ['/**']['ros__parameters']) == set(SimConfig.field_names())
    assert cfg.load_vehicle() == load_params()


def test_flat_yaml_and_non_strict(tmp_path):
    path = tmp_path / 'sim.yaml'
    path.write_text('dt: 0.02\nactuator_mode: fins\nlockstep: true\n')
    with pytest.raises(ConfigError, match="unknown key 'lockstep'"):
        SimConfig.from_yaml(path)
    cfg = SimConfig.from_yaml(path, strict=False)
    assert cfg.dt == 0.02 and cfg.actuator_mode == 'fins'


@pytest.mark.parametrize('key, value, match', [
    ('dt', 0.0, 'dt must be > 0'),
    ('dt', float('nan'), 'dt must be finite'),
    ('dt', '0.01', 'dt must be a number'),
    ('dt', True, 'dt must be a number'),
    ('fin_limit', 2.0, 'fin_limit must be < pi/2'),
    ('fin_time_constant', -0.1, 'fin_time_constant must be >= 0'),
    ('actuator_mode', 'magic', 'actuator_mode must be one of'),
    ('dfz_enabled', 1, 'dfz_enabled must be true or false'),
    ('noise_seed', 1.5, 'noise_seed must be an integer'),
    ('current_ned', [0.0, 0.1], 'current_ned must be a list of 3'),
    ('initial_nu', [1.54, 0, 0, 0, float('inf'), 0], r'initial_nu\[4\] must be finite'),
    ('vehicle_file', '', 'vehicle_file must be'),
])
def test_bad_config_names_the_key(tmp_path, key, value, match):
    with pytest.raises(ConfigError, match=match):
        SimConfig.from_dict({key: value})
    path = tmp_path / 'sim.yaml'
    path.write_text(yaml.safe_dump({'auv_dive_simulator': {'ros__parameters': {key: value}}}))
    with pytest.raises(ConfigError, match=match) as info:
        SimConfig.from_yaml(path)
    assert str(path) in str(info.value)


def test_invalid_yaml_and_missing_file(tmp_path: Path):
    path = tmp_path / 'sim.yaml'
    path.write_text('auv_dive_simulator: {ros__parameters: {dt: [0.01}\n')
    with pytest.raises(ConfigError, match='invalid YAML'):
        SimConfig.from_yaml(path)
    with pytest.raises(ConfigError, match='cannot read'):
        SimConfig.from_yaml(tmp_path / 'nope.yaml')
    with pytest.raises(ConfigError, match='does not exist'):
        SimConfig(vehicle_file=str(tmp_path / 'nope.yaml')).load_vehicle()


def test_step_count_time_and_copies(params):
    plant = Plant(params, SimConfig(dt=0.01))
    plant.step(0.054, FINS_ZERO)  # round(5.4) = 5 steps
    np.testing.assert_allclose(plant.t, 0.05, rtol=1e-15)
    for _ in range(1000):
        plant.step(0.05, FINS_ZERO)
    assert plant.t == pytest.approx(50.05, abs=1e-12)  # no drift: t = k dt
    x = plant.x
    x[0] = 1e9
    assert plant.x[0] != 1e9
    with pytest.raises(ValueError, match='duration must be finite'):
        plant.step(float('nan'), FINS_ZERO)
    with pytest.raises(ValueError, match='cmd.pitch_torque must be finite'):
        plant.step(0.1, ActuatorCommand(pitch_torque=float('inf')))
    with pytest.raises(ValueError, match='x0 must be'):
        Plant(params, SimConfig(), x0=np.zeros(5))


def test_save_restore_resumes_exactly(params):
    cfg = SimConfig(actuator_mode='fins', noise_enabled=True)
    plant = Plant(params, cfg)
    plant.step(5.0, ActuatorCommand(pitch_torque=1.0, rudder=0.05))
    plant.measure()
    saved = plant.get_state()
    plant.step(5.0, ActuatorCommand(pitch_torque=-1.0))
    x_a, m_a = plant.x, plant.measure()
    other = Plant(params, cfg)
    other.set_state(saved)
    other.step(5.0, ActuatorCommand(pitch_torque=-1.0))
    np.testing.assert_array_equal(other.x, x_a)
    np.testing.assert_array_equal(other.measure().eta, m_a.eta)
    with pytest.raises(ValueError, match='missing keys'):
        other.set_state({'t': 0.0})


def test_measure_and_truth_are_consistent(params):
    plant = Plant(params, SimConfig(actuator_mode='fins'))
    plant.step(3.0, ActuatorCommand(pitch_torque=0.8))
    meas, truth = plant.measure(), plant.truth()
    xd = plant.derivative()
    assert meas.eta.shape == (6,) and meas.nu.shape == (6,) and meas.nu_dot.shape == (6,)
    np.testing.assert_array_equal(meas.nu_dot, xd[6:])
    assert meas.z_dot == xd[2] == truth['z_dot']
    np.testing.assert_allclose(truth['f_q'] + truth['b'] * truth['tau'], xd[10], rtol=1e-12)
    np.testing.assert_allclose(truth['b_inv_f_q'], truth['f_q'] / truth['b'], rtol=1e-15)
    np.testing.assert_allclose(truth['tau'], meas.pitch_torque, rtol=1e-12)


def _turn(params, x0=None, hold_pitch=False, seconds=300.0):
    """Run with fins at zero and return the mean heading rate (deg/s) of the last 100 s."""
    plant = Plant(params, SimConfig(dfz_enabled=False), x0=x0)
    t, psi = [], []
    while plant.t < seconds - 1e-9:
        if hold_pitch:  # ideal pitch torque holding theta = 0, stern planes at zero
            x = plant.x
            cmd = ActuatorCommand(pitch_torque=-20.0 * x[4] - 20.0 * x[10])
        else:
            cmd = FINS_ZERO
        plant.step(0.1, cmd)
        t.append(plant.t)
        psi.append(plant.x[5])
    t, psi = np.array(t), np.array(psi)
    late = t > seconds - 100.0
    return math.degrees(np.polyfit(t[late], psi[late], 1)[0]), plant


def test_paper_turn_about_6_deg_per_s(params):
    # the paper: fins at zero, 1.54 m/s -> a turn of about 6 deg/s from the propeller torque
    rate_held, plant = _turn(params, hold_pitch=True)
    assert 5.0 < rate_held < 8.0  # measured 6.71 deg/s
    # roll settles where the righting moment balances the propeller torque (K eq.)
    roll = math.asin(params.Kprop / (params.zg * params.W))  # -5.3 deg, to port
    np.testing.assert_allclose(plant.x[3], roll, atol=math.radians(1.0))
    np.testing.assert_allclose(plant.x[6], 1.54, atol=0.01)
    # open loop (pitch free) the turn is about the same, on a pitch limit cycle
    rate_free, _ = _turn(params)
    assert 5.0 < rate_free < 8.0  # measured 6.95 deg/s
    # direction: with Kprop < 0 (roll to port) and a straight start it turns to starboard
    assert rate_held > 0.0 and rate_free > 0.0


def test_turn_is_bistable_and_the_roll_transient_picks_the_side(params):
    # trim roll for the start thrust: Kprop thrust/Xprop = zg W sin(phi)
    thrust = -params.Xuu * 1.54 ** 2
    trim = math.asin(params.Kprop * thrust / params.Xprop / (params.zg * params.W))
    x0 = Plant(params, SimConfig()).x
    x0[3] = 1.01 * trim  # rolled a little past trim: the roll accelerates to starboard ...
    rate_port, _ = _turn(params, x0=x0, hold_pitch=True, seconds=200.0)
    assert -8.0 < rate_port < -5.0  # ... and it turns to port (the paper's "left")
    np.testing.assert_allclose(rate_port, -6.71, atol=0.1)  # measured -6.71 deg/s
    x0[3] = 0.99 * trim  # short of trim: the roll accelerates to port, turn to starboard
    rate_stbd, _ = _turn(params, x0=x0, hold_pitch=True, seconds=200.0)
    np.testing.assert_allclose(rate_stbd, -rate_port, atol=0.05)
    x0[3], x0[11] = 0.0, -0.1  # a level start already turning to port stays in that turn
    rate_kept, _ = _turn(params, x0=x0, hold_pitch=True, seconds=200.0)
    assert -8.0 < rate_kept < -5.0
    mirrored, _ = _turn(dataclasses.replace(params, Kprop=-params.Kprop), hold_pitch=True,
                        seconds=200.0)
    np.testing.assert_allclose(mirrored, -6.71, atol=0.1)


def test_no_propeller_torque_goes_straight(params):
    plant = Plant(dataclasses.replace(params, Kprop=0.0), SimConfig(dfz_enabled=False))
    plant.step(300.0, FINS_ZERO)
    x = plant.x
    np.testing.assert_allclose(x[[1, 3, 4, 5, 7, 8, 9, 10, 11]], 0.0, atol=1e-12)
    np.testing.assert_allclose(x[0], 1.54 * 300.0, rtol=1e-9)
