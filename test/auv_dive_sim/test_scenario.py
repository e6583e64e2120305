"""Closed loop around the REMUS 100 Plant: tracking, robustness, lockstep structure."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.reference import ReferenceStage, StageConfig
from auv_dive_control.laws import make_controller
from auv_dive_control.metrics import compute_metrics
from auv_dive_control.params import load_params_file, validate
from auv_dive_sim.scenario import (ScenarioConfig, load_scenario, make_plant,
                                   measurement_to_state, perturbed_vehicle, run_scenario)
from auv_dive_sim.plant import ActuatorCommand
from auv_dive_sim.remus100 import load_params

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def _params(law: str):
    return validate(load_params_file(CONFIG / f'controller_{law}.yaml'), strict_types=True)


def test_shipped_scenario_is_the_papers() -> None:
    cfg = load_scenario(CONFIG / 'scenario_paper.yaml')
    assert (cfg.duration, cfg.control_rate_hz, cfg.u0, cfg.dfz_gain) == (600.0, 50.0, 1.54,
                                                                         0.01)
    assert (cfg.ref_mean, cfg.ref_amplitude, cfg.ref_omega) == (10.0, 3.0, 0.2)
    assert cfg.actuator_mode == 'fins' and cfg.fin_limit_deg == 15.0


def test_robust_tracks_the_paper_trajectory_with_stern_planes() -> None:
    cfg = load_scenario(CONFIG / 'scenario_paper.yaml')
    log = run_scenario(make_controller(_params('robust')), cfg)
    m = compute_metrics(log)
    assert log.meta['stopped_at'] is None and m['diverged'] == 0.0
    assert m['rms_e_z'] < 0.07, m['rms_e_z']                 # measured 0.024 m
    # the fins really are the actuator: achieved torque = Muu_ds u^2 ds, within +-15 deg
    assert np.abs(log['stern_plane']).max() <= np.radians(15.0) + 1e-12
    # the speed-scheduled authority 0.92 |M_delta| u^2 15 deg (3.51 N m at 1.54 m/s)
    assert np.all(np.abs(log['tau_cmd']) <= log.internal('tau_limit') + 1e-12)
    assert 3.3 < float(np.median(log.internal('tau_limit'))) < 3.7
    np.testing.assert_allclose(log['tau_achieved'][1:], -6.15 * log['stern_plane'][1:]
                               * (1.54 * np.ones(len(log) - 1)) ** 2, rtol=0.05, atol=0.02)


def test_paper_variant_diverges_with_stern_planes() -> None:
    """The study's finding (spec): the corrected paper law loses the REMUS with real fins."""
    cfg = load_scenario(CONFIG / 'scenario_paper.yaml').replace(duration=300.0,
                                                                physics_dt=0.02)
    m = compute_metrics(run_scenario(make_controller(_params('paper')), cfg))
    assert m['diverged'] == 1.0 and m['rms_e_z'] > 1.0


@pytest.mark.slow
def test_robust_beats_baselines_under_coefficient_errors() -> None:
    """+-30 % on every hydrodynamic coefficient, 5 seeded plants, 250 s each."""
    cfg = load_scenario(CONFIG / 'scenario_paper.yaml').replace(duration=250.0,
                                                                physics_dt=0.02)
    rng = np.random.default_rng(1)
    plants = [perturbed_vehicle(load_params(), rng, 0.3) for _ in range(5)]
    rms = {law: [] for law in ('robust', 'pid', 'backstepping')}
    div = {law: [] for law in rms}
    for vehicle in plants:
        for law in rms:
            m = compute_metrics(run_scenario(make_controller(_params(law)), cfg,
                                             vehicle=vehicle))
            # a diverged run (or one stopped early, rms NaN) counts as infinitely bad
            rms[law].append(np.inf if m['diverged'] else m['rms_e_z'])
            div[law].append(m['diverged'])
    r = np.array(rms['robust'])
    assert not any(div['robust']) and r.max() < 0.10, r      # measured 0.065 .. 0.074 m
    for base in ('pid', 'backstepping'):
        b = np.array(rms[base])
        assert r.max() <= b.max() and r.mean() <= b.mean(), (base, r, b)


def test_runner_is_the_lockstep_loop() -> None:
    """measure at t_k -> step -> plant.step(T_c): a hand-written loop gives the same log."""
    cfg = ScenarioConfig(duration=6.0)
    log = run_scenario(make_controller(_params('robust')), cfg)
    plant = make_plant(cfg)
    ctrl = make_controller(_params('robust'))
    ref = cfg.reference()
    stage = ReferenceStage(StageConfig())        # the runtime's reference stage (defaults)
    taus, zs = [], []
    for _ in range(300):
        meas = plant.measure()
        state = measurement_to_state(meas)
        shaped = stage.step(ref(state.t), float(state.eta[2]), float(state.z_dot),
                            float(state.nu[0]), 0.02)
        tau = ctrl.step(state, shaped, 0.02)
        taus.append(tau)
        zs.append(meas.eta[2])
        plant.step(0.02, ActuatorCommand(pitch_torque=tau, speed=1.54))
    np.testing.assert_array_equal(log['tau_cmd'], taus)
    np.testing.assert_array_equal(log['z'], zs)
    np.testing.assert_allclose(log['t'], np.arange(300) * 0.02, atol=1e-12)
    np.testing.assert_array_equal(log['e_z'], log['z'] - log['z_d'])


def test_scenario_file_errors(tmp_path: Path) -> None:
    f = tmp_path / 's.yaml'
    f.write_text('duration: 10.0\nspeed: 2.0\n')
    with pytest.raises(ParameterError, match="unknown key 'speed'"):
        load_scenario(f)
    f.write_text('duration: -1.0\n')
    with pytest.raises(ParameterError, match='duration must be a finite number > 0'):
        load_scenario(f)
    with pytest.raises(ParameterError, match='must divide the control period'):
        ScenarioConfig(physics_dt=0.015)
    with pytest.raises(ParameterError, match="actuator_mode must be 'ideal' or 'fins'"):
        ScenarioConfig(actuator_mode='torque')


def test_plants_of_the_scenario_models() -> None:
    from auv_dive_sim.diving3 import DIVING3
    from auv_dive_sim.remus100 import REMUS100
    from auv_dive_sim.scenario import make_batch_plant, sim_config
    three = ScenarioConfig(model='diving3')             # default actuator_mode 'fins'
    assert sim_config(three).actuator_mode == 'ideal'   # the 3-state model takes tau
    plant = make_plant(three)
    assert plant.model is DIVING3 and plant.x.tolist() == [10.0, 0.0, 0.0, 0.0]
    assert make_plant(ScenarioConfig()).model is REMUS100
    noisy = ScenarioConfig(sim={'noise_enabled': True, 'noise_seed': 3})
    many = make_batch_plant([ScenarioConfig(), noisy])
    assert many.n == 2 and many.configs[1].noise_seed == 3
    with pytest.raises(ParameterError, match='one vehicle model'):
        make_batch_plant([ScenarioConfig(), three])


def test_a_runtime_owns_its_reference() -> None:
    from auv_dive_control.runtime import ControllerRuntime
    rt = ControllerRuntime.headless(make_controller(_params('pid')), 50.0,
                                    reference=ScenarioConfig().reference())
    cfg = ScenarioConfig(duration=1.0)
    log = run_scenario(rt, cfg)
    ref_log = run_scenario(make_controller(_params('pid')), cfg)
    np.testing.assert_array_equal(log['tau_cmd'], ref_log['tau_cmd'])
    assert log.meta['law'] == 'pid'
    with pytest.raises(ParameterError, match='owns its reference'):
        run_scenario(rt, cfg, reference=cfg.reference())
