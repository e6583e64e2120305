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


# -- command limits: every finite command keeps the plant finite ------------------------
def test_ideal_torque_is_clipped_to_its_limit_and_reported(params):
    plant = Plant(params, SimConfig(torque_limit=40.0))
    res = plant.step(0.05, ActuatorCommand(pitch_torque=1e9))
    assert res.finite and res.clipped.pitch_torque and res.clipped.any()
    assert res.applied.pitch_torque == 40.0 and plant.last_step is res
    assert plant.measure().pitch_torque == 40.0 == plant.inputs[4]
    res = plant.step(0.05, ActuatorCommand(pitch_torque=-39.0))
    assert not res.clipped.any() and plant.measure().pitch_torque == -39.0
    assert SimConfig().torque_limit == 100.0          # the documented default


@pytest.mark.parametrize('mode', ['ideal', 'fins'])
def test_huge_finite_commands_leave_the_plant_finite(params, mode):
    """A 1e9 N m torque (then 1e300) held for 10 min: clipped or saturated, never NaN."""
    plant = Plant(params, SimConfig(actuator_mode=mode))
    for tau in (1e9, -1e300):
        res = plant.step(300.0, ActuatorCommand(pitch_torque=tau, speed=1e9, rudder=-1e9))
        assert res.finite and np.all(np.isfinite(plant.x))
        assert res.clipped == (True, False, True, True)
        assert res.applied.speed == 2.5 and res.applied.rudder == -SimConfig().fin_limit
    m = plant.measure()
    assert np.all(np.isfinite(m.eta)) and np.all(np.isfinite(m.nu))
    assert abs(m.rudder) <= SimConfig().fin_limit and abs(m.stern_plane) <= SimConfig().fin_limit
    assert abs(plant.inputs[2]) <= SimConfig().thrust_max
    res = plant.step(1.0, ActuatorCommand(stern_plane=7.0))
    assert res.clipped.stern_plane and res.applied.stern_plane == SimConfig().fin_limit


def test_fins_report_a_torque_beyond_their_authority(params):
    plant = Plant(params, SimConfig(actuator_mode='fins'))
    authority = abs(params.Muu_ds) * 1.54 ** 2 * SimConfig().fin_limit     # about 3.8 N m
    assert not plant.step(0.05, ActuatorCommand(pitch_torque=0.9 * authority)).clipped.any()
    res = plant.step(0.05, ActuatorCommand(pitch_torque=1.1 * authority))
    assert res.clipped.pitch_torque and res.applied.pitch_torque == 1.1 * authority


def test_limit_config_errors():
    with pytest.raises(ConfigError, match='torque_limit must be > 0'):
        SimConfig(torque_limit=0.0)
    with pytest.raises(ConfigError, match=r'speed must be within \+-speed_max \(2.0 m/s\)'):
        SimConfig(speed=2.2, speed_max=2.0)
    with pytest.raises(ValueError, match='cmd.speed must be finite'):
        Plant(load_params(), SimConfig()).step(0.1, ActuatorCommand(speed=float('nan')))


# -- a batch is the same plant with a batch axis ---------------------------------------
def _configs():
    base = dict(actuator_mode='fins', current_enabled=True, noise_enabled=True)
    return [SimConfig(**base, noise_seed=4, current_ned=(0.1, 0.2, 0.0), fin_limit=0.2),
            SimConfig(**base, noise_seed=9, current_ned=(-0.2, 0.0, 0.05), speed=1.3),
            SimConfig(actuator_mode='fins', fin_time_constant=0.0, dfz_gain=0.02)]


def _drive(plant, k):
    n = 3 if plant.batched else None
    scale = np.array([1.0, -2.0, 0.5]) if n else 1.0
    if k < 40:
        return ActuatorCommand(pitch_torque=scale * math.sin(0.1 * k), rudder=0.05)
    if k < 60:
        return ActuatorCommand(stern_plane=scale * 0.1, speed=2.0)
    return ActuatorCommand(pitch_torque=scale * 9.0)       # beyond the fins' authority


def test_batch_plant_equals_single_plants(params):
    vehicles = [params, dataclasses.replace(params, Mqq=-150.0, B=300.0), params]
    cfgs = _configs()
    many = Plant.batch(vehicles, cfgs)
    singles = [Plant(v, c) for v, c in zip(vehicles, cfgs)]
    for k in range(80):
        cmd = _drive(many, k)
        res = many.step(0.05, cmd)
        assert res.finite.shape == (3,) and np.all(res.finite)
        for i, one in enumerate(singles):
            scale = (1.0, -2.0, 0.5)[i]
            c1 = _drive(one, k)
            c1 = c1._replace(**{f: (None if v is None else (v * scale if f in (
                'pitch_torque', 'stern_plane') else v)) for f, v in c1._asdict().items()})
            r1 = one.step(0.05, c1)
            assert tuple(bool(np.asarray(c)[i]) for c in res.clipped) == tuple(r1.clipped)
    mb, tb = many.measure(), many.truth()
    for i, one in enumerate(singles):
        m1, t1 = one.measure(), one.truth()
        np.testing.assert_allclose(many.x[:, i], one.x, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(mb.eta[:, i], m1.eta, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(mb.nu_dot[:, i], m1.nu_dot, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose([mb.z_dot[i], mb.stern_plane[i], mb.pitch_torque[i]],
                                   [m1.z_dot, m1.stern_plane, m1.pitch_torque], rtol=1e-10,
                                   atol=1e-12)
        for key in ('f_q', 'b', 'b_inv_f_q', 'tau', 'q_dot', 'dfz', 'thrust'):
            np.testing.assert_allclose(tb[key][i], t1[key], rtol=1e-9, atol=1e-12, err_msg=key)
    assert any(np.any(c) for c in many.last_step.clipped)


def test_batch_vehicle_does_not_depend_on_its_neighbours(params):
    cfgs = _configs()
    full = Plant.batch([params] * 3, cfgs)
    pair = Plant.batch([params] * 2, cfgs[1:])
    for k in range(60):
        cmd = _drive(full, k)
        full.step(0.05, cmd)
        pair.step(0.05, cmd._replace(**{f: (v[1:] if isinstance(v, np.ndarray) else v)
                                        for f, v in cmd._asdict().items()}))
    np.testing.assert_array_equal(full.x[:, 1:], pair.x)
    np.testing.assert_array_equal(full.measure().eta[:, 1:], pair.measure().eta)


def test_batch_keeps_stepping_the_finite_vehicles(params):
    many = Plant.batch([params] * 2, [SimConfig()] * 2)
    state = many.get_state()
    state['x'][6][0] = float('inf')        # vehicle 0's surge turns infinite
    many.set_state(state)
    res = many.step(0.1, ActuatorCommand(pitch_torque=1.0))
    np.testing.assert_array_equal(res.finite, [False, True])
    one = Plant(params, SimConfig())
    one.step(0.1, ActuatorCommand(pitch_torque=1.0))
    np.testing.assert_allclose(many.x[:, 1], one.x, rtol=1e-13, atol=1e-15)
    with pytest.raises(FloatingPointError, match='simulation diverged'):
        one.set_state({**one.get_state(), 'x': [float('nan')] * 12})
        one.step(0.01, ActuatorCommand())


def test_batch_construction_errors(params):
    with pytest.raises(ConfigError, match='one config per vehicle'):
        Plant.batch([params] * 2, [SimConfig()])
    with pytest.raises(ConfigError, match='one physics step and one actuator mode'):
        Plant.batch([params] * 2, [SimConfig(), SimConfig(dt=0.02)])
    with pytest.raises(ValueError, match='cmd.pitch_torque must be a number or 2 numbers'):
        Plant.batch([params] * 2, [SimConfig()] * 2).step(
            0.1, ActuatorCommand(pitch_torque=np.ones(3)))
