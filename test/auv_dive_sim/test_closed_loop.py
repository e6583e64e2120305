"""The one closed loop: one vehicle and a batch, observer hook, stopping, any model."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auv_dive_control.laws import make_batch_controller
from auv_dive_control.laws import make_controller
from auv_dive_control.params import load_params_file, validate
from auv_dive_control.reference import Reference, SinusoidReference, StageConfig
from auv_dive_control.runtime import ControllerRuntime, RuntimeConfig
from auv_dive_sim.closed_loop import (RUNTIME_PREFIX, LawBatch, LawController, Period,
                                      measured_state, measurement_to_state, run_closed_loop,
                                      run_closed_loop_batch)
from auv_dive_sim.frames import body_velocity_over_ground
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig
from auv_dive_sim.scenario import ScenarioConfig, make_batch_plant, make_plant

from .toy_models import TOY, ToyParams

CONFIG = Path(__file__).resolve().parents[2] / 'config'
TC = 0.02
NO_STAGE = StageConfig(envelope=False, governor=False)


def _params(law: str):
    return validate(load_params_file(CONFIG / f'controller_{law}.yaml'), strict_types=True)


def _runtime(law: str = 'robust', ref=None) -> ControllerRuntime:
    # reference stage (envelope, governor) off: the runtime equals the bare law here
    return ControllerRuntime.headless(make_controller(_params(law)), 1.0 / TC,
                                      reference=ref or SinusoidReference(),
                                      config=RuntimeConfig(stage=NO_STAGE))


def test_the_runtime_is_the_one_vehicle_controller() -> None:
    """control(state) steps the law once: the runtime's row is the prefix + the law's."""
    rt = _runtime()
    law = make_controller(_params('robust'))
    plant = make_plant(ScenarioConfig(duration=1.0))
    state = measurement_to_state(plant.measure())
    out = rt.control(state)
    ref = SinusoidReference()(state.t)
    assert out.tau == law.step(state, ref, TC) and out.ref == ref and out.safe is False
    assert rt.internal_names == RUNTIME_PREFIX + law.internal_names
    np.testing.assert_array_equal(out.internals[:6], [state.t, *ref, out.tau, 0.0])
    np.testing.assert_array_equal(out.internals[6:], law.internals())


def test_observer_sees_every_period_before_the_plant_steps() -> None:
    plant = make_plant(ScenarioConfig(duration=2.0))
    seen: list[Period] = []
    log = run_closed_loop(plant, _runtime(), 100, TC, 1.54, 50.0, {'law': 'robust'},
                          observer=seen.append)
    assert [p.k for p in seen] == list(range(100)) and len(log) == 100
    np.testing.assert_allclose([p.measurement.t for p in seen], np.arange(100) * TC,
                               atol=1e-12)
    np.testing.assert_array_equal([p.output.tau for p in seen], log['tau_cmd'])
    np.testing.assert_array_equal([p.truth['b_inv_f_q'] for p in seen], log['b_inv_f_q'])
    assert all(p.plant is plant for p in seen)
    # the state the controller saw: velocity over ground (R nu)_z = z_dot
    p = seen[50]
    np.testing.assert_array_equal(p.state.nu, body_velocity_over_ground(
        p.measurement.eta, p.measurement.nu, p.measurement.z_dot))
    # internals: the law's names, the runtime prefix is in the columns already
    assert log.internal_names == make_controller(_params('robust')).internal_names
    np.testing.assert_array_equal(log.internals[50], p.output.internals[6:])
    assert log.meta == {'law': 'robust', 'stopped_at': None}
    # truth=False: no truth, b_inv_f_q NaN, same trajectory
    quiet: list[Period] = []
    log2 = run_closed_loop(make_plant(ScenarioConfig(duration=2.0)), _runtime(), 100, TC,
                           1.54, 50.0, truth=False, observer=quiet.append)
    assert all(p.truth is None for p in quiet) and np.all(np.isnan(log2['b_inv_f_q']))
    np.testing.assert_array_equal(log2['tau_cmd'], log['tau_cmd'])


def test_a_run_stops_at_the_error_bound_and_logs_that_row() -> None:
    cfg = ScenarioConfig(duration=10.0, initial_eta=(0.0, 0.0, 7.0, 0.0, 0.0, 0.0))
    log = run_closed_loop(make_plant(cfg), _runtime(), 500, TC, 1.54, 2.5)
    assert len(log) == 1 and log.meta['stopped_at'] == 0.0      # |e_z| = 3 m > 2.5 m
    # z_d rises from 10 m: the error grows first and passes 3.05 m
    log = run_closed_loop(make_plant(cfg), _runtime(), 500, TC, 1.54, 3.05)
    assert 1 < len(log) < 500 and abs(log['e_z'][-1]) >= 3.05
    assert log.meta['stopped_at'] == pytest.approx(log['t'][-1], abs=1e-12)
    assert np.all(np.abs(log['e_z'][:-1]) < 3.05)


def _toy_plant(growths, batched):
    ps = [ToyParams(growth=g) for g in growths]
    cfgs = [SimConfig(dfz_enabled=False, initial_nu=(1.54, 0.0, 0.0, 0.0, 0.01, 0.0))] * len(ps)
    if batched:
        return Plant.batch(ps, cfgs, model=TOY)
    return Plant(ps[0], cfgs[0], model=TOY)


def test_a_diverging_plant_stops_after_its_step_in_both_loops() -> None:
    """The unstable toy overflows; one vehicle and a batch stop it at the same plant.t."""
    law = make_controller({'law': 'pid'})
    ref = SinusoidReference(10.0, 0.0, 0.2)
    one = run_closed_loop(_toy_plant([900.0], False), LawController(law, ref, TC), 500, TC,
                          1.54, math.inf)
    stopped = one.meta['stopped_at']
    assert stopped is not None and 0.0 < stopped < 10.0
    assert stopped == pytest.approx(one['t'][-1] + TC, abs=1e-12)   # after its last step
    laws = LawBatch([(slice(0, 2), make_batch_controller(validate({'law': 'pid'}), 2))],
                    ref, TC)
    logs = run_closed_loop_batch(_toy_plant([900.0, 0.0], True), laws, 500, TC, 1.54,
                                 math.inf)
    assert logs[0].meta['stopped_at'] == stopped and len(logs[0]) == len(one)
    np.testing.assert_allclose(logs[0]['tau_cmd'], one['tau_cmd'], rtol=1e-12)
    # the stable toy beside it ran to the end, as it does alone
    alone = run_closed_loop(_toy_plant([0.0], False), LawController(
        make_controller({'law': 'pid'}), ref, TC), 500, TC, 1.54, math.inf)
    assert logs[1].meta['stopped_at'] is None and len(logs[1]) == 500
    np.testing.assert_allclose(logs[1]['z'], alone['z'], rtol=1e-13)
    np.testing.assert_allclose(logs[1]['tau_cmd'], alone['tau_cmd'], rtol=1e-12, atol=1e-14)
    # the controller runtime instead answers the runaway (|q| > 3 rad/s) with its safe state
    safe = run_closed_loop(_toy_plant([900.0], False), ControllerRuntime.headless(
        make_controller({'law': 'pid'}), 1.0 / TC, reference=ref), 500, TC, 1.54, math.inf)
    assert safe.meta['stopped_at'] == stopped
    assert safe['tau_cmd'][-1] == 0.0 and safe.internal('safe') is None   # prefix stripped


def test_bare_law_controller_equals_the_runtime_on_a_clean_run() -> None:
    cfg = ScenarioConfig(duration=4.0)
    bare = run_closed_loop(make_plant(cfg), LawController(
        make_controller(_params('robust')), cfg.reference(), TC), 200, TC, 1.54, 50.0)
    rt = run_closed_loop(make_plant(cfg), _runtime('robust', cfg.reference()), 200, TC,
                         1.54, 50.0)
    np.testing.assert_array_equal(bare['tau_cmd'], rt['tau_cmd'])
    np.testing.assert_array_equal(bare.internals, rt.internals)


def _batch_runs(cfgs, laws_by_vehicle, periods):
    groups, start = [], 0
    names = list(dict.fromkeys(laws_by_vehicle))
    order = [i for name in names for i, law in enumerate(laws_by_vehicle) if law == name]
    for name in names:
        k = laws_by_vehicle.count(name)
        groups.append((slice(start, start + k), make_batch_controller(_params(name), k)))
        start += k
    plant = make_batch_plant([cfgs[i] for i in order])
    logs = run_closed_loop_batch(plant, LawBatch(groups, cfgs[0].reference(), TC), periods,
                                 TC, 1.54, 10.0 * cfgs[0].divergence_bound)
    out = [None] * len(cfgs)
    for j, i in enumerate(order):
        out[i] = logs[j]
    return out


def test_batch_loop_equals_single_runs_and_ignores_its_neighbours() -> None:
    noisy = {'noise_enabled': True, 'current_enabled': True, 'current_ned': [0.1, 0.2, 0.0]}
    cfgs = [ScenarioConfig(duration=20.0, sim={**noisy, 'noise_seed': s},
                           initial_eta=(0.0, 0.0, 9.0 + 0.5 * s, 0.0, 0.0, 0.0))
            for s in range(4)]
    laws = ['robust', 'pid', 'backstepping', 'robust']
    together = _batch_runs(cfgs, laws, 1000)
    for cfg, law, log in zip(cfgs, laws, together):
        single = run_closed_loop(make_plant(cfg), _runtime(law, cfg.reference()), 1000, TC,
                                 1.54, 50.0, truth=False)
        assert log.internal_names == single.internal_names or law != 'robust'
        for c in ('z', 'theta', 'q', 'tau_cmd', 'tau_achieved', 'stern_plane', 'e_theta'):
            np.testing.assert_allclose(log[c], single[c], rtol=1e-10, atol=1e-12, err_msg=c)
    # bit for bit: vehicle 3 alone (a batch of one) and among the others
    again = _batch_runs([cfgs[3]], ['robust'], 1000)[0]
    for c in ('z', 'tau_cmd', 'theta'):
        np.testing.assert_array_equal(again[c], together[3][c])
    np.testing.assert_array_equal(again.internals, together[3].internals)


def test_diving3_runs_through_the_same_loop_as_a_batch() -> None:
    cfgs = [ScenarioConfig(model='diving3', duration=10.0, actuator_mode='ideal',
                           initial_eta=(0.0, 0.0, z, 0.0, 0.0, 0.0)) for z in (9.0, 11.0)]
    together = _batch_runs(cfgs, ['paper', 'paper'], 500)
    for cfg, log in zip(cfgs, together):
        single = run_closed_loop(make_plant(cfg), _runtime('paper', cfg.reference()), 500,
                                 TC, 1.54, 50.0, to_state=measured_state)
        np.testing.assert_allclose(log['tau_cmd'], single['tau_cmd'], rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(log['stern_plane'], 0.0)


def test_loop_argument_errors() -> None:
    plant = make_plant(ScenarioConfig(duration=1.0))
    laws = LawBatch([(slice(0, 2), make_batch_controller(validate({'law': 'pid'}), 2))],
                    SinusoidReference(), TC)
    with pytest.raises(ValueError, match='takes a one-vehicle plant'):
        run_closed_loop(make_batch_plant([ScenarioConfig()] * 2), _runtime(), 1, TC, 1.5, 5.0)
    with pytest.raises(ValueError, match='needs a batch plant'):
        run_closed_loop_batch(plant, laws, 1, TC, 1.5, 5.0)
    with pytest.raises(ValueError, match='must cover vehicles 0..2 once'):
        LawBatch([(slice(0, 2), None), (slice(1, 3), None)], SinusoidReference(), TC)


def test_a_constant_reference_and_plain_command_reach_the_plant() -> None:
    """The loop holds exactly the controller's torque and the speed set-point."""
    class Fixed:
        internal_names = ('t',)

        def control(self, state):
            ref = Reference(10.0, 0.0, 0.0)
            return type('Out', (), {'tau': 1.25, 'ref': ref, 'internals': np.array([state.t]),
                                    'safe': False})()

    plant = make_plant(ScenarioConfig(duration=1.0, actuator_mode='ideal'))
    log = run_closed_loop(plant, Fixed(), 10, TC, 1.3, 50.0)
    assert plant.last_step.applied == ActuatorCommand(1.25, None, 0.0, 1.3)
    np.testing.assert_array_equal(log['tau_achieved'][1:], 1.25)
    assert log.internal_names == ('t',) and math.isnan(log['theta_d'][0])
