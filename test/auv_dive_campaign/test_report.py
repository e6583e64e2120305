"""Report: percentiles, divergence rate, paired draws, winners, files."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auv_dive_campaign import storage
from auv_dive_campaign.backends import InlineBackend
from auv_dive_campaign.report import build_report, percentile, write_report
from auv_dive_campaign.runner import run_campaign
from auv_dive_campaign.spec import load_campaign


@pytest.mark.parametrize('p', [1, 37, 50, 90, 99, 100])
def test_percentile_is_nearest_rank(p: float) -> None:
    v = np.random.default_rng(3).normal(size=57)
    # numpy's inverted_cdf is the nearest-rank definition (Hyndman & Fan type 1).
    assert percentile(v, p) == np.percentile(v, p, method='inverted_cdf')
    assert percentile(np.array([1.0, np.inf]), 50) == 1.0
    assert percentile(np.array([1.0, np.inf]), 51) == math.inf
    assert math.isnan(percentile(np.array([]), 50))


def _rows() -> list[dict]:
    rows = []
    # A: RMS 0.1 .. 1.0 over draws 0..9; B: 0.2 everywhere but diverges on draw 9;
    # draw 5 has an error for B -> left out of the paired statistics.
    for d in range(10):
        rows.append({'run_index': 2 * d, 'draw_index': d, 'controller': 'A', 'seed': d,
                     'status': 'ok', 'rms_depth_error_m': 0.1 * (d + 1),
                     'max_depth_error_m': 0.3 * (d + 1), 'effort_rms_Nm': 1.0,
                     'saturation_time_s': 0.0})
        b = {'run_index': 2 * d + 1, 'draw_index': d, 'controller': 'B', 'seed': d,
             'status': 'ok', 'rms_depth_error_m': 0.2, 'max_depth_error_m': 0.5,
             'effort_rms_Nm': 2.0, 'saturation_time_s': 3.0}
        if d == 9:
            b.update(status='diverged', rms_depth_error_m=50.0)
        if d == 5:
            b = {k: b[k] for k in ('run_index', 'draw_index', 'controller', 'seed')}
            b.update(status='error', message='boom')
        rows.append(b)
    return rows


def test_report_statistics_by_hand() -> None:
    rep = build_report(storage.rows_to_table(_rows()))
    assert rep.controllers == ['A', 'B'] and rep.n_paired == 9
    assert rep.counts['B'] == {'ok': 8, 'diverged': 1, 'error': 1, 'crashed': 0}
    assert rep.divergence_rate == {'A': 0.0, 'B': pytest.approx(1 / 9)}
    a_rms = [0.1 * (d + 1) for d in range(10) if d != 5]  # 9 paired draws
    assert rep.stats['A']['rms_depth_error_m']['p50'] == pytest.approx(sorted(a_rms)[4])
    assert rep.stats['B']['rms_depth_error_m']['p50'] == 0.2
    assert rep.stats['B']['rms_depth_error_m']['p90'] == math.inf  # 1 of 9 diverged
    assert rep.stats['B']['effort_rms_Nm']['n'] == 8  # diverged run left out
    assert rep.winners['rms_depth_error_m'] == {50: ['B'], 90: ['A'], 99: ['A']}
    # paired wins: A lowest on draws 0 (0.1 < 0.2) and 9 (B diverged); tie on draw 1.
    assert rep.paired_wins == {'A': pytest.approx(3 / 9), 'B': pytest.approx(7 / 9)}


def test_write_report_files(synth_campaign, tmp_path: Path) -> None:
    spec = load_campaign(synth_campaign(draws=6))
    run_campaign(spec, tmp_path / 'o', InlineBackend(), progress=False)
    rep, text = write_report(tmp_path / 'o')
    for name in ('summary.md', 'summary.json', 'summary.csv', 'distributions.png'):
        assert (tmp_path / 'o' / 'report' / name).stat().st_size > 0
    assert 'RMS depth error (m) p50:' in text and '| stiff |' in text
    assert (tmp_path / 'o' / 'report' / 'distributions.png').read_bytes()[:4] == b'\x89PNG'
    assert rep.n_paired == 6
