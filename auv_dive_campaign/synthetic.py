"""
A cheap synthetic run function, for exercising the campaign machinery.

Not a vehicle model: a linear depth-error loop ``e'' = -b (kp e + kd e') - c e' + d e``
with a saturated input, integrated with semi-implicit Euler, where ``b`` and ``c`` are
the drawn factors ``coef.gain`` and ``coef.damping`` and ``d`` the drawn
``dfz_coefficient``. A run costs about a millisecond, so tests and benches of the
backends, storage and resume do not depend on the simulator's speed.

The controller "params file" is YAML with ``kp`` and ``kd`` (1/s^2, 1/s) and optional
test knobs: ``raise_on_draws`` (raise inside the run), ``crash_on_draws`` (kill the
worker process with ``os._exit``) and ``sleep_s`` (wall time added per run).
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from .errors import CampaignConfigError
from .runner import RunOutcome

DT = 0.05  # s
NOISE_STD = 0.01  # m, depth-error measurement noise at sensor_noise_scale = 1
KNOBS = ('kp', 'kd', 'raise_on_draws', 'crash_on_draws', 'sleep_s')


def coefficient_names() -> tuple[str, ...]:
    """Return the synthetic plant's perturbable coefficients."""
    return ('gain', 'damping')


def _load(path: str | Path) -> dict[str, Any]:
    data = yaml.safe_load(Path(path).read_text()) or {}
    for k in data:
        if k not in KNOBS:
            msg = f'unknown key {k!r} (expected {", ".join(KNOBS)})'
            raise CampaignConfigError(msg)
    for k in ('kp', 'kd'):
        if not isinstance(data.get(k), (int, float)):
            msg = f'{k} must be a number, got {data.get(k)!r}'
            raise CampaignConfigError(msg)
    return data


def check_controller_file(path: str | Path) -> None:
    """Validate a synthetic controller file."""
    _load(path)


def _setup(task: Any) -> tuple[dict[str, Any], int, np.ndarray]:
    p = _load(task.controller_file)
    if task.draw_index in (p.get('crash_on_draws') or []):
        os._exit(3)
    if task.draw_index in (p.get('raise_on_draws') or []):
        msg = f'synthetic failure on draw {task.draw_index}'
        raise RuntimeError(msg)
    if p.get('sleep_s'):
        time.sleep(float(p['sleep_s']))
    n = int(round(float(task.scenario_overrides.get('duration', 20.0)) / DT))
    scale = task.draw.get('sensor_noise_scale', 1.0)
    noise = NOISE_STD * scale * np.random.default_rng(task.seed).standard_normal(n)
    return p, n, noise


def _simulate(kp: np.ndarray, kd: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray,
              e0: np.ndarray, u_max: np.ndarray, noise: np.ndarray) -> dict[str, np.ndarray]:
    """Integrate every loop at once; arrays of shape (m,), noise (m, n)."""
    e, ed = e0.astype(float).copy(), np.zeros_like(e0, dtype=float)
    n = noise.shape[1]
    sq = np.zeros_like(e)
    emax = np.abs(e)
    u2 = np.zeros_like(e)
    sat = np.zeros_like(e)
    with np.errstate(over='ignore', invalid='ignore'):
        for k in range(n):
            u = -(kp * (e + noise[:, k]) + kd * ed)
            sat += np.abs(u) >= u_max
            u = np.clip(u, -u_max, u_max)
            ed = ed + DT * (b * u - c * ed + d * e)
            e = e + DT * ed
            sq += e * e
            emax = np.maximum(emax, np.abs(e))
            u2 += u * u
    return {'rms_depth_error_m': np.sqrt(sq / n), 'max_depth_error_m': emax,
            'effort_rms_Nm': np.sqrt(u2 / n), 'saturation_time_s': sat * DT}


def _outcomes(tasks: Sequence[Any], metrics: dict[str, np.ndarray]) -> list[Any]:
    out = []
    for i, t in enumerate(tasks):
        m = {k: float(v[i]) for k, v in metrics.items()}
        bound = t.max_depth_error or 25.0
        bad = not np.isfinite(m['max_depth_error_m']) or m['max_depth_error_m'] > bound
        out.append(RunOutcome('diverged' if bad else 'ok', m,
                              'depth error beyond divergence limit' if bad else ''))
    return out


def _arrays(tasks: Sequence[Any], params: Sequence[dict[str, Any]]) -> list[np.ndarray]:
    def col(f: Any) -> np.ndarray:
        return np.array([f(t, p) for t, p in zip(tasks, params)], dtype=float)
    return [col(lambda t, p: p['kp']), col(lambda t, p: p['kd']),
            col(lambda t, p: t.draw.get('coef.gain', 1.0)),
            col(lambda t, p: 0.5 * t.draw.get('coef.damping', 1.0)),
            col(lambda t, p: t.draw.get('dfz_coefficient', 0.0)),
            col(lambda t, p: t.draw.get('initial_depth', 1.0)),
            col(lambda t, p: t.draw.get('fin_limit_deg', 15.0) / 5.0)]


def run(task: Any) -> Any:
    """Run one synthetic loop; return a `RunOutcome`."""
    p, _, noise = _setup(task)
    kp, kd, b, c, d, e0, u_max = _arrays([task], [p])
    return _outcomes([task], _simulate(kp, kd, b, c, d, e0, u_max, noise[None, :]))[0]


def run_batched(tasks: Sequence[Any]) -> list[Any]:
    """Run many synthetic loops at once, vectorised (same results as `run`)."""
    setups = [_setup(t) for t in tasks]
    n = {s[1] for s in setups}
    if len(n) != 1:
        msg = 'batched synthetic runs need one duration'
        raise ValueError(msg)
    noise = np.stack([s[2] for s in setups])
    kp, kd, b, c, d, e0, u_max = _arrays(tasks, [s[0] for s in setups])
    return _outcomes(tasks, _simulate(kp, kd, b, c, d, e0, u_max, noise))


run_batched.batched = True  # type: ignore[attr-defined]
