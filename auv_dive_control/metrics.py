"""
Tracking metrics of a :class:`~auv_dive_control.runlog.RunLog` (nothing else needed).

Steady-state figures use samples with ``t >= transient`` (default: the log's
``meta['transient']``, 100 s in the paper scenario). A run *diverged* when any logged
state or command is non-finite, the run stopped early, or ``|e_z|`` exceeded
``divergence_bound`` (m) after the transient.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from auv_dive_control.runlog import RunLog

__all__ = ['compute_metrics', 'estimate_norms', 'format_table', 'METRIC_ROWS']

METRIC_ROWS: tuple[tuple[str, str, float], ...] = (
    ('rms_e_z', 'RMS e_z (m)', 1.0), ('max_e_z', 'max |e_z| (m)', 1.0),
    ('rms_e_theta', 'RMS e_theta (deg)', 180.0 / math.pi),
    ('max_e_theta', 'max |e_theta| (deg)', 180.0 / math.pi),
    ('rms_e_q', 'RMS e_q (deg/s)', 180.0 / math.pi),
    ('max_e_q', 'max |e_q| (deg/s)', 180.0 / math.pi),
    ('rms_tau', 'RMS tau_cmd (N m)', 1.0), ('max_tau', 'max |tau_cmd| (N m)', 1.0),
    ('sat_fraction', 'time saturated (%)', 100.0),
    ('max_W_norm', 'max ||W_hat||', 1.0), ('max_L', 'max L_hat', 1.0),
    ('diverged', 'diverged', 1.0),
)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if len(x) else float('nan')


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if len(x) else float('nan')


def estimate_norms(log: RunLog) -> dict[str, np.ndarray]:
    """Adaptive estimates over time: ``W_norm``, ``L1..L5``, ``rho_hat`` where the law has them."""
    out = {}
    for name in ('W_norm', 'L1', 'L2', 'L3', 'L4', 'L5', 'rho_hat'):
        col = log.internal(name)
        if col is not None:
            out[name] = col
    return out


def compute_metrics(log: RunLog, transient: float | None = None,
                    divergence_bound: float | None = None) -> dict[str, float]:
    """Return the metrics dict (keys of :data:`METRIC_ROWS` plus ``passed``, ``n``)."""
    transient = float(log.meta.get('transient', 100.0) if transient is None else transient)
    bound = float(log.meta.get('divergence_bound', 5.0) if divergence_bound is None
                  else divergence_bound)
    t = log['t']
    sel = t >= transient
    m: dict[str, float] = {'n': float(np.count_nonzero(sel)), 'transient': transient}
    for key in ('e_z', 'e_theta', 'e_q'):
        x = log[key][sel]
        m[f'rms_{key}'] = _rms(x)
        m[f'max_{key}'] = _max_abs(x)
    tau = log['tau_cmd'][sel]
    m['rms_tau'] = _rms(tau)
    m['max_tau'] = _max_abs(tau)
    sat = log['saturated'][sel]
    m['sat_fraction'] = float(np.mean(sat > 0.5)) if len(sat) and not np.all(
        np.isnan(sat)) else float('nan')
    norms = estimate_norms(log)
    m['max_W_norm'] = _max_abs(norms['W_norm']) if 'W_norm' in norms else float('nan')
    ls = [norms[k] for k in ('L1', 'L2', 'L3', 'L4', 'L5') if k in norms]
    m['max_L'] = _max_abs(np.concatenate(ls)) if ls else float('nan')
    core = np.column_stack([log[c] for c in ('z', 'theta', 'q', 'tau_cmd')])
    finite = bool(np.all(np.isfinite(core)))
    stopped = log.meta.get('stopped_at') not in (None, 'None')
    expected_end = t[0] + 0.0 if len(t) == 0 else t[-1]
    too_far = bool(np.any(np.abs(log['e_z'][sel]) > bound)) if np.any(sel) else True
    m['diverged'] = float((not finite) or stopped or too_far)
    m['passed'] = float(m['diverged'] == 0.0)
    m['t_end'] = float(expected_end)
    return m


def format_table(results: Mapping[str, Mapping[str, float]]) -> str:
    """Render metrics of several runs side by side (one column per run label)."""
    labels = list(results)
    width = max([22] + [len(lbl) + 2 for lbl in labels])
    head = f"{'metric':<24}" + ''.join(f'{lbl:>{width}}' for lbl in labels)
    lines = [head, '-' * len(head)]
    for key, text, scale in METRIC_ROWS:
        cells = []
        for lbl in labels:
            v = results[lbl].get(key, float('nan'))
            if key == 'diverged':
                cells.append(f"{'yes' if v else 'no':>{width}}")
            elif isinstance(v, float) and math.isnan(v):
                cells.append(f"{'-':>{width}}")
            else:
                cells.append(f'{v * scale:>{width}.4g}')
        lines.append(f'{text:<24}' + ''.join(cells))
    return '\n'.join(lines)
