"""Batched campaign path (plants + batch laws) against the single-run path, draw by draw."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from auv_dive_campaign import batched, storage
from auv_dive_campaign.backends import LocalBackend
from auv_dive_campaign.runner import execute_batch, make_tasks, run_campaign
from auv_dive_campaign.spec import DEFAULT_RUN_FUNCTION, load_campaign

LAWS = ('robust', 'paper', 'pid', 'backstepping')


def _campaign(tmp_path: Path, draws: int, duration: float, bound: float = 5.0,
              **extra: object) -> Path:
    from auv_dive_control.params import defaults, to_ros_yaml, validate
    files = {}
    for law in LAWS:
        path = tmp_path / f'controller_{law}.yaml'
        path.write_text(to_ros_yaml(validate(defaults(law))))
        files[law] = path.name
    data = {'name': 'batched', 'seed': 321, 'draws': draws, 'controllers': files,
            'scenario': {'overrides': {'duration': duration, 'transient': duration / 4}},
            'uncertainty': {'coefficients': {'spread': 0.3},
                            'weight_minus_buoyancy': {'uniform': [-3.0, 3.0]},
                            'dfz_coefficient': {'uniform': [0.0, 0.02]},
                            'current_speed': {'uniform': [0.0, 0.3]},
                            'current_direction_deg': {'uniform': [0.0, 360.0]},
                            'sensor_noise_scale': {'uniform': [0.5, 2.0]},
                            'initial_depth': {'uniform': [8.0, 12.0]},
                            'initial_pitch_deg': {'uniform': [-5.0, 5.0]},
                            'fin_limit_deg': {'uniform': [12.0, 15.0]}},
            'divergence': {'max_depth_error': bound}}
    data.update(extra)
    path = tmp_path / 'batched.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _assert_same(single: list, together: list, tasks: list) -> None:
    for task, a, b in zip(tasks, single, together):
        assert (a.status, a.message) == (b.status, b.message), task.controller
        assert set(a.metrics) == set(b.metrics)
        for k, v in a.metrics.items():
            np.testing.assert_allclose(b.metrics[k], v, rtol=1e-9, atol=1e-12,
                                       err_msg=f'{task.controller} draw {task.draw_index} {k}')


def test_batched_laws_reproduce_single_runs(tmp_path: Path) -> None:
    """Four laws x 4 noisy drawn plants (+-30 %); with a 1 m bound some diverge or stop."""
    from auv_dive_campaign.closed_loop import run
    tasks = make_tasks(load_campaign(_campaign(tmp_path, draws=4, duration=60.0,
                                               bound=1.0)))
    together = batched.run(tasks, min_batch=2)
    single = [run(t) for t in tasks]
    _assert_same(single, together, tasks)
    status = {o.status for o in together}
    stopped = [o.message.startswith('stopped at') for o in together]
    assert status == {'ok', 'diverged'} and any(stopped) and not all(stopped)
    # the draws matter and every law really ran (different metrics per law and draw)
    rms = {(t.controller, t.draw_index): o.metrics['rms_depth_error_m']
           for t, o in zip(tasks, together)}
    assert len(set(rms.values())) == len(rms)


def test_outcomes_do_not_depend_on_the_batch(tmp_path: Path) -> None:
    """Bit for bit: a run gives the same metrics in any batch (size, neighbours, order)."""
    tasks = make_tasks(load_campaign(_campaign(tmp_path, draws=3, duration=20.0)))
    full = batched.run(tasks, min_batch=2)
    for sub in (tasks[:5], tasks[::-1][:6], tasks[1:3]):
        for t, o in zip(sub, batched.run(sub, min_batch=2)):
            ref = full[tasks.index(t)]
            assert (o.status, o.message) == (ref.status, ref.message)
            for k, v in ref.metrics.items():
                np.testing.assert_equal(o.metrics[k], v, err_msg=f'{t.controller} {k}')


def test_adaptive_internals_reach_the_metrics(tmp_path: Path) -> None:
    """max ||W_hat|| and max L_hat come from the batch law's estimates, as single runs."""
    from auv_dive_campaign.closed_loop import run
    tasks = [t for t in make_tasks(load_campaign(_campaign(tmp_path, draws=2, duration=30.0)))
             if t.controller in ('robust', 'paper')]
    together = batched.run(tasks, min_batch=2)
    _assert_same([run(t) for t in tasks], together, tasks)
    for o in together:
        assert o.metrics['ctl.max_W_norm'] > 0.0 and o.metrics['ctl.max_L'] > 0.0


def test_batched_is_the_default_and_single_runs_stay_selectable(tmp_path: Path) -> None:
    path = _campaign(tmp_path, draws=6, duration=20.0)
    spec = load_campaign(path)
    assert DEFAULT_RUN_FUNCTION == 'auv_dive_campaign.batched:run'
    assert spec.run_function == DEFAULT_RUN_FUNCTION
    data = yaml.safe_load(path.read_text())
    data['run_function'] = 'auv_dive_campaign.closed_loop:run'
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    spec_single = load_campaign(path)
    assert spec_single.run_function == 'auv_dive_campaign.closed_loop:run'
    with LocalBackend(1) as pool:
        run_campaign(spec, tmp_path / 'b', pool, batch_size=24, progress=False)
    rows_b = storage.read_results(tmp_path / 'b').to_pylist()
    rows_s = execute_batch(make_tasks(spec_single))
    assert len(rows_b) == len(rows_s) == 24 >= batched.MIN_BATCH
    for rb, rs in zip(sorted(rows_b, key=lambda r: r['run_index']), rows_s):
        assert [rb[k] for k in ('run_index', 'controller', 'seed', 'status')] == [
            rs[k] for k in ('run_index', 'controller', 'seed', 'status')]
        np.testing.assert_allclose(rb['rms_depth_error_m'], rs['rms_depth_error_m'],
                                   rtol=1e-9)


def test_non_finite_input_falls_back_to_single_runs(tmp_path: Path, monkeypatch) -> None:
    """A law input turning non-finite raises in the batch, so the runner retries run by run."""
    from auv_dive_sim.plant import Plant
    tasks = make_tasks(load_campaign(_campaign(tmp_path, draws=2, duration=4.0)))
    real = Plant.measure

    def poisoned(self):
        meas = real(self)
        if self.batched and self.t >= 2.0:
            meas.nu[4, 1] = np.nan
        return meas

    monkeypatch.setattr(Plant, 'measure', poisoned)
    monkeypatch.setattr(batched, 'MIN_BATCH', 2)    # the runner's call goes vectorised
    with pytest.raises(ValueError, match='controller input nu is not finite'):
        batched.run(tasks, min_batch=2)
    rows = execute_batch(tasks)                     # the fallback: one run at a time
    assert [r['status'] for r in rows] == ['ok'] * len(tasks)


def test_small_batches_run_one_at_a_time(tmp_path: Path, monkeypatch) -> None:
    from auv_dive_campaign import closed_loop
    tasks = make_tasks(load_campaign(_campaign(tmp_path, draws=2, duration=4.0)))
    calls = []
    real = closed_loop.run
    monkeypatch.setattr(closed_loop, 'run', lambda t: calls.append(t) or real(t))
    assert batched.MIN_BATCH > len(tasks)
    single = batched.run(tasks)
    assert calls == tasks
    _assert_same(single, batched.run(tasks, min_batch=2), tasks)
