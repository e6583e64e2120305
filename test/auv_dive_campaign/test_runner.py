"""Runner: reproducible results, resume, divergence/error/crash recording, batching."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from auv_dive_campaign import storage
from auv_dive_campaign.backends import InlineBackend, LocalBackend
from auv_dive_campaign.runner import execute_batch, make_tasks, run_campaign
from auv_dive_campaign.spec import load_campaign
from auv_dive_campaign.synthetic import run as synth_run

VOLATILE = ('worker', 'wall_time_s', 'attempts')


def stable(table: pa.Table) -> dict:
    """Results without the columns that depend on where/when a run ran."""
    return {c: table.column(c).to_pylist() for c in table.column_names if c not in VOLATILE}


def test_same_seed_same_results_inline_vs_pool(synth_campaign, tmp_path: Path) -> None:
    spec = load_campaign(synth_campaign(draws=8))
    run_campaign(spec, tmp_path / 'a', InlineBackend(), progress=False)
    with LocalBackend(2) as pool:
        s = run_campaign(spec, tmp_path / 'b', pool, batch_size=3, progress=False)
    assert s.executed == 16 and s.by_status['ok'] == 16
    a, b = storage.read_results(tmp_path / 'a'), storage.read_results(tmp_path / 'b')
    assert stable(a) == stable(b)
    assert len(set(b.column('worker').to_pylist())) >= 1
    # Paired comparison: both controllers of a draw saw the same seed and plant.
    rows = b.to_pylist()
    for r0, r1 in zip(rows[::2], rows[1::2]):
        assert r0['draw_index'] == r1['draw_index'] and r0['seed'] == r1['seed']
        assert r0['draw.coef.gain'] == r1['draw.coef.gain']
    # A run's seed alone reproduces its metrics (independent re-run in this process).
    task = make_tasks(spec)[5]
    again = synth_run(task)
    assert again.metrics['rms_depth_error_m'] == rows[5]['rms_depth_error_m']


def test_resume_after_interrupt_matches_uninterrupted(synth_campaign, tmp_path: Path) -> None:
    spec = load_campaign(synth_campaign(draws=7))
    full = tmp_path / 'full'
    run_campaign(spec, full, InlineBackend(), progress=False)
    part = tmp_path / 'part'
    # max_runs stops at the batch boundary: 5 -> the 3 batches of 2 that reach it
    s1 = run_campaign(spec, part, InlineBackend(), batch_size=2, max_runs=5, progress=False)
    assert s1.executed == 6 and storage.completed_runs(part) == set(range(6))
    s2 = run_campaign(spec, part, InlineBackend(), batch_size=2, progress=False)
    assert s2.already_done == 6 and s2.executed == 8
    assert stable(storage.read_results(part)) == stable(storage.read_results(full))
    s3 = run_campaign(spec, part, InlineBackend(), progress=False)  # nothing left to do
    assert s3.executed == 0
    meta = pq.read_schema(storage.part_files(part)[-1]).metadata
    assert meta[b'package_version'].decode() == storage.package_version()
    assert meta[b'campaign_sha256'].decode() == spec.digest()


def test_killed_process_loses_no_finished_result(synth_campaign, tmp_path: Path) -> None:
    slow = {'stiff': {'kp': 4.0, 'kd': 3.0, 'sleep_s': 0.04},
            'soft': {'kp': 1.0, 'kd': 1.5, 'sleep_s': 0.04}}
    path = synth_campaign(draws=24, controllers=slow)
    out = tmp_path / 'out'
    cmd = [sys.executable, '-m', 'auv_dive_campaign.cli', 'run', str(path), '--out', str(out),
           '--workers', '2', '--batch-size', '2', '--no-progress']
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60.0
    while len(storage.part_files(out)) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = storage.completed_runs(out)
    assert 0 < len(done) < 48
    before = storage.read_results(out)
    spec = load_campaign(path)
    with LocalBackend(2) as pool:
        s = run_campaign(spec, out, pool, progress=False)
    assert s.already_done == len(done) and s.executed == 48 - len(done)
    after = storage.read_results(out)
    assert after.num_rows == 48
    # Results written before the kill are kept as they were.
    kept = after.filter(pc.is_in(after.column('run_index'),
                                 value_set=before.column('run_index')))
    assert stable(kept) == stable(before)
    fresh = tmp_path / 'fresh'
    with LocalBackend(2) as pool:
        run_campaign(spec, fresh, pool, progress=False)
    assert stable(after) == stable(storage.read_results(fresh))


def test_divergence_and_error_are_recorded(synth_campaign, tmp_path: Path) -> None:
    ctrl = {'good': {'kp': 2.0, 'kd': 2.0},
            'unstable': {'kp': -1.0, 'kd': 0.5},
            'flaky': {'kp': 2.0, 'kd': 2.0, 'raise_on_draws': [1]}}
    spec = load_campaign(synth_campaign(draws=3, controllers=ctrl))
    s = run_campaign(spec, tmp_path / 'o', InlineBackend(), progress=False)
    assert s.by_status == {'ok': 5, 'diverged': 3, 'error': 1, 'crashed': 0}
    rows = storage.read_results(tmp_path / 'o').to_pylist()
    by = {(r['draw_index'], r['controller']): r for r in rows}
    for d in range(3):
        r = by[(d, 'unstable')]
        assert r['status'] == 'diverged' and r['max_depth_error_m'] > 5.0
        assert r['seed'] == by[(d, 'good')]['seed']
        assert by[(d, 'good')]['status'] == 'ok'
    err = by[(1, 'flaky')]
    assert err['status'] == 'error'
    assert err['message'] == 'RuntimeError: synthetic failure on draw 1'
    assert err['rms_depth_error_m'] is None
    assert by[(2, 'flaky')]['status'] == 'ok'


def test_worker_crash_is_isolated_and_reported(synth_campaign, tmp_path: Path) -> None:
    ctrl = {'good': {'kp': 2.0, 'kd': 2.0},
            'bomb': {'kp': 2.0, 'kd': 2.0, 'crash_on_draws': [2]}}
    spec = load_campaign(synth_campaign(draws=6, controllers=ctrl))
    with LocalBackend(2) as pool:
        s = run_campaign(spec, tmp_path / 'c', pool, batch_size=4, progress=False)
    assert s.by_status['crashed'] == 1 and s.by_status['ok'] == 11
    t = storage.read_results(tmp_path / 'c')
    rows = {r['run_index']: r for r in t.to_pylist()}
    crashed = [r for r in rows.values() if r['status'] == 'crashed']
    assert [(r['draw_index'], r['controller']) for r in crashed] == [(2, 'bomb')]
    assert crashed[0]['attempts'] == 2 and 'terminated abruptly' in crashed[0]['message']
    # Every other run matches a crash-free campaign with the same seed.
    clean = load_campaign(synth_campaign(draws=6, controllers={
        'good': ctrl['good'], 'bomb': {'kp': 2.0, 'kd': 2.0}}, name='clean'))
    run_campaign(clean, tmp_path / 'ref', InlineBackend(), progress=False)
    ref = {r['run_index']: r for r in storage.read_results(tmp_path / 'ref').to_pylist()}
    for i, r in rows.items():
        if r['status'] != 'crashed':
            assert r['rms_depth_error_m'] == ref[i]['rms_depth_error_m']


def test_batched_run_function_matches_single(synth_campaign, tmp_path: Path) -> None:
    spec = load_campaign(synth_campaign(draws=5))
    tasks = make_tasks(spec)
    single = execute_batch(tasks)
    renamed = [t.__class__(**{**t.__dict__,
                              'run_function': 'auv_dive_campaign.synthetic:run_batched'})
               for t in tasks]
    batched = execute_batch(renamed)
    for a, b in zip(single, batched):
        for k in ('rms_depth_error_m', 'max_depth_error_m', 'effort_rms_Nm',
                  'saturation_time_s'):
            np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=0.0)
        assert a['status'] == b['status']
    # The vectorised function itself (execute_batch would fall back to single runs).
    from auv_dive_campaign.synthetic import run_batched
    direct = run_batched(tasks)
    for t, o in zip(tasks, direct):
        np.testing.assert_allclose(o.metrics['rms_depth_error_m'],
                                   synth_run(t).metrics['rms_depth_error_m'], rtol=1e-12)


def test_bad_run_function_output_is_an_error_row(synth_campaign) -> None:
    spec = load_campaign(synth_campaign(draws=1))
    task = make_tasks(spec)[0]
    bad = task.__class__(**{**task.__dict__, 'run_function': 'builtins:repr'})
    (row,) = execute_batch([bad])
    assert row['status'] == 'error' and 'expected RunOutcome or dict' in row['message']


@pytest.mark.parametrize('workers', [0, -2])
def test_bad_worker_count(workers: int) -> None:
    with pytest.raises(ValueError, match='workers must be > 0'):
        LocalBackend(workers)
