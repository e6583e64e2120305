"""
doc/adding-a-law.md is executable: its module and params file, taken from the page
verbatim, make a working law through the registry (scalar and batch).
"""
from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

import auv_dive_control.laws as laws_pkg
from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import (defaults, law_names, make_batch_controller, make_controller,
                                   refresh, schema, validate)
from auv_dive_control.metrics import compute_metrics
from auv_dive_control.params import load_params_file
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState
from auv_dive_sim.scenario import ScenarioConfig, run_scenario

DOC = Path(__file__).resolve().parents[3] / 'doc' / 'adding-a-law.md'


def _blocks() -> dict[str, str]:
    """The fenced blocks of the page that follow a ``<!-- file: PATH -->`` marker."""
    text = DOC.read_text()
    found = re.findall(r'<!-- file: (\S+) -->\n```\w+\n(.*?)```', text, flags=re.S)
    return dict(found)


@pytest.fixture
def pd_law(tmp_path: Path) -> Iterator[Path]:
    """Install the page's module as ``auv_dive_control.laws.pd`` for one test."""
    blocks = _blocks()
    assert set(blocks) == {'auv_dive_control/laws/pd.py', 'config/controller_pd.yaml'}
    (tmp_path / 'pd.py').write_text(blocks['auv_dive_control/laws/pd.py'])
    (tmp_path / 'controller_pd.yaml').write_text(blocks['config/controller_pd.yaml'])
    laws_pkg.__path__.append(str(tmp_path))
    try:
        refresh()
        yield tmp_path
    finally:
        laws_pkg.__path__.remove(str(tmp_path))
        sys.modules.pop('auv_dive_control.laws.pd', None)
        refresh()


def test_the_documented_law_registers_and_its_file_validates(pd_law: Path) -> None:
    assert 'pd' in law_names() and law_names()[0] == 'robust'
    assert schema('pd')[0].choices == law_names()
    shipped = validate(load_params_file(pd_law / 'controller_pd.yaml'), strict_types=True)
    assert shipped.as_dict() == defaults('pd')
    with pytest.raises(ParameterError, match='theta_max must be > 0'):
        validate({'law': 'pd', 'theta_max': -0.1})
    with pytest.raises(ParameterError, match="unknown parameter 'k1' for law 'pd'"):
        validate({'law': 'pd', 'k1': 1.0})


def test_the_documented_law_tracks_and_matches_the_batch(pd_law: Path) -> None:
    cfg = ScenarioConfig(model='diving3', duration=200.0, physics_dt=0.02,
                         actuator_mode='ideal')
    log = run_scenario(make_controller({'law': 'pd'}), cfg)
    m = compute_metrics(log)
    assert log.meta['stopped_at'] is None and m['rms_e_z'] < 0.3, m['rms_e_z']
    # scalar == batch per vehicle, through the saturation branch
    n = 3
    one = [make_controller({'law': 'pd'}) for _ in range(n)]
    many = make_batch_controller({'law': 'pd'}, n)
    rng = np.random.default_rng(0)
    seen_sat = 0.0
    for k in range(200):
        eta = np.zeros((6, n))
        eta[2] = 10.0 + rng.normal(0.0, 1.0, n)
        eta[4] = rng.normal(0.0, 0.2, n)
        nu = np.zeros((6, n))
        nu[0], nu[4] = 1.54, rng.normal(0.0, 0.1, n)
        z_dot = rng.normal(0.0, 0.2, n)
        ref = Reference(10.0, 0.1 * np.sin(0.1 * k), 0.0)
        tau = many.step(eta, nu, z_dot, ref, 0.02)
        for i, c in enumerate(one):
            t = c.step(VehicleState(0.02 * k, eta[:, i], nu[:, i], float(z_dot[i])), ref, 0.02)
            np.testing.assert_allclose(tau[i], t, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(many.internals()[:, i], c.internals(), rtol=1e-12,
                                       atol=1e-15)
        seen_sat += float(many.internal('saturated').sum())
    assert seen_sat > 0


def test_the_documented_law_holds_its_filter_while_saturated(pd_law: Path) -> None:
    """A hand-derived step of the page's equations, with and without saturation."""
    c = make_controller({'law': 'pd'})
    ref = Reference(10.0, 0.0, 0.0)

    def state(z: float, theta: float, q: float) -> VehicleState:
        return VehicleState(0.0, np.array([0, 0, z, 0, theta, 0.0]),
                            np.array([1.54, 0, 0, 0, q, 0.0]), 0.0)

    c.step(state(10.2, 0.0, 0.0), ref, 0.02)          # theta_f starts at 0.6 * 0.2
    names = c.internal_names
    assert c.internals()[names.index('theta_d')] == pytest.approx(0.12, rel=1e-12)
    tau = c.step(state(10.3, 0.1, 0.0), ref, 0.02)
    a = 0.02 / (0.5 + 0.02)
    theta_f = 0.12 + a * (0.18 - 0.12)
    assert tau == pytest.approx(-40.0 * (0.1 - theta_f), rel=1e-12)
    c.step(state(10.3, 0.1, 0.5), ref, 0.02)          # saturates: the filter holds
    assert c.internals()[names.index('saturated')] == 1.0
    held = c.state.theta_f
    assert held == pytest.approx(theta_f, rel=1e-12)
