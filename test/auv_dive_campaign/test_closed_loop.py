"""End to end on the real headless scenario: draws reach the plant, results reproduce."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_dive_campaign import storage
from auv_dive_campaign.backends import LocalBackend
from auv_dive_campaign.closed_loop import apply_draw, scenario_config
from auv_dive_campaign.errors import CampaignConfigError
from auv_dive_campaign.runner import make_tasks, run_campaign
from auv_dive_campaign.spec import load_campaign

SHORT = {'duration': 20.0, 'transient': 5.0}


def _controller_file(tmp_path: Path, law: str, **changes: object) -> Path:
    from auv_dive_control.params import defaults, to_ros_yaml, validate
    path = tmp_path / f'controller_{law}.yaml'
    path.write_text(to_ros_yaml(validate({**defaults(law), **changes})))
    return path


def _campaign(tmp_path: Path, draws: int = 2, **extra: object) -> Path:
    files = {law: _controller_file(tmp_path, law).name for law in ('pid', 'backstepping')}
    data = {'name': 'e2e', 'seed': 5, 'draws': draws, 'controllers': files,
            'scenario': {'overrides': dict(SHORT)},
            'uncertainty': {'coefficients': {'spread': 0.2},
                            'weight_minus_buoyancy': {'uniform': [-2.0, 2.0]},
                            'dfz_coefficient': {'uniform': [0.0, 0.02]},
                            'initial_depth': {'uniform': [9.0, 11.0]},
                            'fin_limit_deg': {'uniform': [12.0, 15.0]},
                            'sensor_noise_scale': {'uniform': [0.5, 1.5]}}}
    data.update(extra)
    path = tmp_path / 'e2e.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_real_scenario_end_to_end(tmp_path: Path) -> None:
    from auv_dive_control.laws import make_controller
    from auv_dive_control.metrics import compute_metrics
    from auv_dive_control.params import load_params_file
    from auv_dive_sim.closed_loop import LawController
    from auv_dive_sim.scenario import ScenarioConfig, run_scenario
    from auv_dive_sim.plant import SimConfig
    from auv_dive_sim.remus100 import load_params

    spec = load_campaign(_campaign(tmp_path))
    with LocalBackend(2) as pool:
        s = run_campaign(spec, tmp_path / 'out', pool, batch_size=2, progress=False)
    assert s.executed == 4 and s.by_status['error'] == 0 and s.by_status['crashed'] == 0
    rows = storage.read_results(tmp_path / 'out').to_pylist()
    assert {r['draw.coef.Mqq'] for r in rows} and len({r['seed'] for r in rows}) == 2
    # Independent path: perturb the vehicle and scenario by hand, run the core directly.
    nominal = load_params()
    noise = SimConfig()
    for r in rows:
        coef = {k[10:]: getattr(nominal, k[10:]) * v for k, v in r.items()
                if k.startswith('draw.coef.')}
        assert len(coef) == 40
        vehicle = dataclasses.replace(nominal, B=nominal.W - r['draw.weight_minus_buoyancy'],
                                      **coef)
        sim = {'noise_enabled': True, 'noise_seed': r['seed']}
        for f in ('noise_position_std', 'noise_depth_std', 'noise_attitude_std',
                  'noise_velocity_std', 'noise_rate_std', 'noise_depth_rate_std',
                  'noise_acceleration_std'):
            sim[f] = getattr(noise, f) * r['draw.sensor_noise_scale']
        cfg = ScenarioConfig(duration=20.0, transient=5.0,
                             dfz_gain=r['draw.dfz_coefficient'],
                             fin_limit_deg=r['draw.fin_limit_deg'],
                             initial_eta=(0.0, 0.0, r['draw.initial_depth'], 0.0, 0.0, 0.0),
                             sim=sim)
        ctl = make_controller(load_params_file(dict(spec.controllers)[r['controller']]))
        # the campaign steps the bare law (as its batched path does), not the runtime
        bare = LawController(ctl, cfg.reference(), cfg.control_period)
        m = compute_metrics(run_scenario(bare, cfg, vehicle=vehicle))
        np.testing.assert_allclose(
            [r['rms_depth_error_m'], r['max_depth_error_m'], r['effort_rms_Nm']],
            [m['rms_e_z'], m['max_e_z'], m['rms_tau']], rtol=1e-12)
        assert r['status'] == ('diverged' if m['diverged'] else 'ok')
    # The draw matters: the same controller on two draws gives different results.
    pid = [r['rms_depth_error_m'] for r in rows if r['controller'] == 'pid']
    assert pid[0] != pid[1]


def test_apply_draw_mapping() -> None:
    from auv_dive_sim.remus100 import load_params
    cfg = scenario_config(None, {'duration': 30.0, 'sim': {'noise_depth_std': 0.02}})
    vehicle = load_params()
    draw = {'coef.Zww': 1.1, 'weight_minus_buoyancy': 1.5, 'dfz_coefficient': 0.02,
            'fin_limit_deg': 12.0, 'speed': 1.4, 'initial_depth': 8.0,
            'initial_pitch_deg': 5.0, 'current_speed': 0.2, 'current_direction_deg': 90.0,
            'sensor_noise_scale': 2.0}
    c2, v2 = apply_draw(cfg, vehicle, {'noise_depth_std': 0.02}, draw, 77, 3.0)
    assert v2.Zww == pytest.approx(1.1 * vehicle.Zww) and v2.Mqq == vehicle.Mqq
    assert v2.B == pytest.approx(vehicle.W - 1.5)
    assert (c2.dfz_gain, c2.fin_limit_deg, c2.u0, c2.divergence_bound) == (0.02, 12.0, 1.4, 3.0)
    assert c2.initial_eta[2] == 8.0 and c2.initial_eta[4] == pytest.approx(math.radians(5.0))
    assert c2.initial_nu[0] == 1.4 and c2.duration == 30.0
    np.testing.assert_allclose(c2.sim['current_ned'], [0.0, 0.2, 0.0], atol=1e-15)
    assert c2.sim['noise_enabled'] and c2.sim['noise_seed'] == 77
    assert c2.sim['noise_depth_std'] == pytest.approx(0.04)
    assert vehicle.Zww == load_params().Zww  # the nominal is not mutated


@pytest.mark.parametrize('change, match', [
    ({'uncertainty': {'coefficients': {'per_coefficient': {'Zfoo': 0.1}}}},
     r"per_coefficient.Zfoo.*unknown coefficient 'Zfoo' \(known: Xu_dot"),
    ({'uncertainty': {'coefficients': {'spread': -0.1}}}, r'spread.*>= 0'),
    ({'scenario': {'overrides': {'durration': 5.0}}},
     r"scenario.overrides.durration.*unknown scenario key"),
    ({'scenario': {'overrides': {'duration': -5.0}}}, r"'scenario'.*duration must be"),
    ({'controllers': {'pid': 'controller_nope.yaml'}},
     r"controllers.pid.*'controller_nope.yaml' not found"),
])
def test_bad_real_campaigns(tmp_path: Path, change: dict, match: str) -> None:
    path = _campaign(tmp_path)
    data = yaml.safe_load(path.read_text())
    data.update(change)
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(CampaignConfigError, match=match):
        load_campaign(path)


def test_bad_controller_params_named(tmp_path: Path) -> None:
    path = _campaign(tmp_path)
    ctl = tmp_path / 'controller_pid.yaml'
    ctl.write_text(ctl.read_text().replace('kp_z: 1.0', 'kp_z: -1.0'))
    with pytest.raises(CampaignConfigError, match=r'controllers.pid.*kp_z'):
        load_campaign(path)


def test_tasks_are_paired(tmp_path: Path) -> None:
    spec = load_campaign(_campaign(tmp_path, draws=3))
    tasks = make_tasks(spec)
    assert [t.run_index for t in tasks] == list(range(6))
    for a, b in zip(tasks[::2], tasks[1::2]):
        assert a.seed == b.seed and a.draw == b.draw and a.controller != b.controller


def test_skipping_the_truth_changes_no_metric(tmp_path: Path) -> None:
    from auv_dive_campaign.closed_loop import run
    spec = load_campaign(_campaign(tmp_path, draws=1))
    for task in make_tasks(spec):
        fast, full = run(task), run(task, skip_truth=False)
        assert fast.status == full.status
        for k, v in full.metrics.items():
            np.testing.assert_equal(fast.metrics[k], v, err_msg=k)


def test_batched_plants_match_single_runs(tmp_path: Path) -> None:
    from auv_dive_campaign import batched
    from auv_dive_campaign.closed_loop import run
    path = _campaign(tmp_path, draws=3, uncertainty={
        'coefficients': {'spread': 0.2}, 'weight_minus_buoyancy': {'uniform': [-2.0, 2.0]},
        'current_speed': {'uniform': [0.0, 0.3]},
        'current_direction_deg': {'uniform': [0.0, 360.0]},
        'sensor_noise_scale': {'uniform': [0.5, 2.0]},
        'initial_pitch_deg': {'uniform': [-5.0, 5.0]},
        'fin_limit_deg': {'uniform': [12.0, 15.0]}})
    data = yaml.safe_load(path.read_text())
    # A tight bound: some runs end 'diverged' and 'paper' is stopped early (|e_z| > 10 x
    # bound) - a stopped vehicle must not disturb the others of the batch.
    data['controllers']['paper'] = _controller_file(tmp_path, 'paper').name
    data['divergence'] = {'max_depth_error': 0.3}
    path.write_text(yaml.safe_dump(data))
    tasks = make_tasks(load_campaign(path))
    together = batched.run(tasks, min_batch=2)
    assert batched.run.batched
    for task, b in zip(tasks, together):
        a = run(task)
        assert a.status == b.status, task.controller
        assert a.message == b.message
        # Same arithmetic in the same order; numpy vs math sin/cos may differ by an ulp.
        for k, v in a.metrics.items():
            np.testing.assert_allclose(b.metrics[k], v, rtol=1e-9, atol=1e-12, err_msg=k)
    stopped = [o.message.startswith('stopped at') for o in together]
    assert any(stopped) and not all(stopped)
