"""Metrics on synthetic run logs with known answers."""
from __future__ import annotations

import numpy as np

from auv_dive_control.metrics import compute_metrics, format_table
from auv_dive_control.runlog import COLUMNS, RunLog


def _log(n: int = 20001, dt: float = 0.01, **over) -> RunLog:
    t = np.arange(n) * dt
    cols = {c: np.zeros(n) for c in COLUMNS}
    cols['t'] = t
    cols['e_z'] = 0.2 * np.sin(2 * np.pi * t)
    cols['e_theta'] = 0.1 * np.cos(2 * np.pi * t)
    cols['e_q'] = np.full(n, 0.05)
    cols['tau_cmd'] = np.where(t < 150.0, 1.0, -2.0)
    cols['saturated'] = (t >= 175.0).astype(float)
    cols['z'] = 10.0 + cols['e_z']
    cols.update(over)
    ints = np.column_stack([np.linspace(0, 3, n), np.full(n, 0.5)])
    meta = {'transient': 100.0, 'divergence_bound': 1.0, 'stopped_at': None}
    return RunLog(cols, ints, ('W_norm', 'L1'), meta)


def test_known_values() -> None:
    m = compute_metrics(_log())
    np.testing.assert_allclose(m['rms_e_z'], 0.2 / np.sqrt(2), rtol=1e-3)
    np.testing.assert_allclose(m['max_e_z'], 0.2, rtol=1e-6)
    np.testing.assert_allclose(m['rms_e_theta'], 0.1 / np.sqrt(2), rtol=1e-3)
    np.testing.assert_allclose(m['rms_e_q'], 0.05, rtol=1e-12)
    np.testing.assert_allclose(m['rms_tau'], np.sqrt((1.0 * 50 + 4.0 * 50) / 100), rtol=1e-3)
    np.testing.assert_allclose(m['sat_fraction'], 0.25, atol=1e-3)
    np.testing.assert_allclose(m['max_W_norm'], 3.0)
    assert m['max_L'] == 0.5 and m['diverged'] == 0.0 and m['passed'] == 1.0
    assert 'RMS e_z (m)' in format_table({'a': m, 'b': m})


def test_divergence_detection() -> None:
    t = np.arange(20001) * 0.01
    assert compute_metrics(_log(e_z=np.where(t > 150, 2.0, 0.0)))['diverged'] == 1.0
    z = np.zeros(20001)
    z[-1] = np.nan
    assert compute_metrics(_log(z=z))['diverged'] == 1.0
    # a bound violation during the transient does not count
    assert compute_metrics(_log(e_z=np.where(t < 50, 3.0, 0.0)))['diverged'] == 0.0
