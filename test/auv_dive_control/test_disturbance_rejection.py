"""Robust law: integral action on a heave bias (W - B) and the complementary depth filter."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import make_controller
from auv_dive_control.metrics import compute_metrics
from auv_dive_control.params import load_params_file, validate
from auv_dive_sim.scenario import load_scenario, run_scenario
from auv_dive_sim.remus100 import load_params

CONFIG = Path(__file__).resolve().parents[2] / 'config'
# The robust law as shipped before the bias estimate and the depth filter.
OLD = {'k1': 0.6, 'z_filter.enabled': False, 'bias.gamma': 0.0, 'bias.depth_gamma': 0.0}


def _robust(**over):
    p = load_params_file(CONFIG / 'controller_robust.yaml')
    p.update(over)
    return make_controller(validate(p))


def _run(controller, vehicle=None, noise: bool = False):
    cfg = load_scenario(CONFIG / 'scenario_paper.yaml').replace(duration=200.0,
                                                                physics_dt=0.02)
    if noise:       # the simulator's default sensor noise (depth 0.01 m, ...)
        cfg = cfg.replace(sim={**dict(cfg.sim), 'noise_enabled': True, 'noise_seed': 3})
    log = run_scenario(controller, cfg, vehicle=vehicle)
    late = log['t'] >= cfg.transient
    return log, late, compute_metrics(log)


@pytest.mark.slow
def test_robust_rejects_constant_heave_bias() -> None:
    """W - B = 2 N (heavy): the bias estimate removes the steady depth offset."""
    v = load_params()
    heavy = dataclasses.replace(v, B=v.W - 2.0)
    new_log, late, m_new = _run(_robust(), heavy)
    old_log, _, m_old = _run(_robust(**OLD), heavy)
    mean_new = float(np.mean(new_log['e_z'][late]))
    mean_old = float(np.mean(old_log['e_z'][late]))
    assert abs(mean_new) < 0.015, mean_new           # measured about 0.007 m
    assert abs(mean_old) > 0.03, mean_old             # measured about 0.05 m
    assert m_new['rms_e_z'] < m_old['rms_e_z']
    d_hat = new_log.internal('d_hat')[late]
    # d_hat settles (integral action), inside its projection bound
    assert np.all(np.abs(d_hat) <= 0.5) and np.std(d_hat[-500:]) < 0.02


@pytest.mark.slow
def test_depth_filter_rejects_depth_sensor_noise() -> None:
    """At the simulator's default noise the old law's torque chatters into a limit cycle."""
    _, _, m_new = _run(_robust(), noise=True)
    _, _, m_old = _run(_robust(**OLD), noise=True)
    assert m_new['rms_e_z'] < 0.10, m_new['rms_e_z']      # measured about 0.07 m
    assert m_old['rms_e_z'] > 0.15, m_old['rms_e_z']      # measured about 0.26 m
    assert m_new['rms_tau'] < 0.6 * m_old['rms_tau']


# The filter's own tests (analytic noise attenuation, no lag on a ramp) are in
# test_depth_filter.py.


def test_paper_defaults_leave_the_law_unchanged() -> None:
    """Paper config: filter off, d_hat = 0, e_z_f = e_z on every step."""
    from auv_dive_control.reference import Reference
    from auv_dive_control.state import VehicleState
    c = make_controller(validate(load_params_file(CONFIG / 'controller_paper.yaml')))
    for k in range(50):
        eta = np.array([0.0, 0.0, 10.5 + 0.01 * k, 0.0, 0.05, 0.0])
        c.step(VehicleState(0.02 * k, eta, np.array([1.54, 0, 0.01, 0, 0.01, 0]), 0.02),
               Reference(10.0, 0.1, 0.0), 0.02)
        v = dict(zip(c.internal_names, c.internals()))
        assert v['d_hat'] == 0.0 and v['e_z_f'] == v['e_z']


def test_bias_parameters_are_validated() -> None:
    with pytest.raises(ParameterError, match='bias.gamma'):
        _robust(**{'bias.gamma': -1.0})
    with pytest.raises(ParameterError, match='bias.init'):
        _robust(**{'bias.init': 0.8})
    with pytest.raises(ParameterError, match='z_filter.omega'):
        _robust(**{'z_filter.omega': 0.0})
