"""
The scenario suite and the headline figures of issue 11 (robust, stern planes).

One module-scoped run of every ``config/scenarios`` case with every law (two worker
processes) is shared by the tests. Every figure of ``doc/results.md`` (the table the suite
command prints) and of the README's summary block is pinned within 5 %; the approximation
ratio comes from the simulator's truth log ``b_inv_f_q``, not from the law's own internals.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_sim.suite import (LAWS, TRANSFER_SWITCH, Case, approximation_ratio,
                                format_summary, format_table, learning_transfer, load_case,
                                load_cases, run_suite)
from figures import mismatches, readme_blocks

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / 'doc' / 'results.md'


def _documented() -> dict[tuple[str, str], dict[str, str]]:
    """Rows of the suite table in doc/results.md: (case, law) -> column -> text."""
    rows: dict[tuple[str, str], dict[str, str]] = {}
    head: list[str] = []
    for line in RESULTS.read_text().splitlines():
        if not line.startswith('|') or line.startswith('|---'):
            continue
        cells = [c.strip() for c in line.strip('|').split('|')]
        if cells[0] == 'case':
            head = cells
            continue
        if head and len(cells) == len(head):
            rows[(cells[0], cells[1])] = dict(zip(head, cells))
    return rows


@pytest.fixture(scope='module')
def robust_suite() -> tuple[dict[tuple[str, str], dict[str, float]], dict[str, Any],
                            list[Case]]:
    cases = load_cases()
    results, traces = run_suite(cases, list(LAWS), workers=2,
                                keep=lambda c, law: c == 'paper')
    return results, traces, cases


def test_cases_cover_the_issue() -> None:
    names = {c.name for c in load_cases()}
    assert {'paper', 'raw_steps', 'prefiltered_steps', 'rate_5hz', 'rate_10hz', 'rate_20hz',
            'rate_100hz', 'speed_1p2', 'speed_2p0', 'speed_2p3', 'fin_rate_10dps',
            'dive_from_surface'} <= names


@pytest.mark.slow
def test_robust_rms_per_case_is_the_documented_one(robust_suite) -> None:
    """Every robust row of doc/results.md within 5 % (the runs are deterministic)."""
    results, _, cases = robust_suite
    doc = _documented()
    for case in cases:
        m = results[(case.name, 'robust')]
        row = doc[(case.name, 'robust')]
        assert row['diverged'] == ('yes' if m['diverged'] else 'no'), case.name
        assert m['rms'] == pytest.approx(float(row['RMS (m)']), rel=0.05), case.name


@pytest.mark.slow
def test_every_documented_figure_is_the_suite_s(robust_suite) -> None:
    """doc/results.md's table and the README's summary are what the suite prints (5 %)."""
    results, _, cases = robust_suite
    names = [c.name for c in cases]
    table = format_table(results, names, list(LAWS))
    problems = mismatches(readme_blocks(RESULTS)['suite-table'], table)
    assert not problems, '\n'.join(problems) + '\nproduced:\n' + table
    summary = format_summary(results, names, list(LAWS))
    block = readme_blocks().get('suite')
    assert block is not None, 'README has no <!-- figures: suite --> block'
    problems = mismatches(block, summary)
    assert not problems, '\n'.join(problems) + '\nproduced:\n' + summary


@pytest.mark.slow
def test_robust_meets_the_targets_in_every_feasible_case(robust_suite) -> None:
    results, _, cases = robust_suite
    for case in cases:
        m = results[(case.name, 'robust')]
        assert not m['diverged'], case.name
        if case.name != 'speed_1p2':                       # infeasible, reported (below)
            assert m['rms'] <= 0.10, (case.name, m['rms'])
    assert results[('paper', 'robust')]['rms'] <= 0.07


@pytest.mark.slow
def test_network_learns_b_inv_f_q_from_the_truth_log(robust_suite) -> None:
    """Paper scenario: RMS(W^T phi - b^-1 f_q) / RMS(b^-1 f_q) <= 0.3 for t >= 300 s."""
    _, traces, _ = robust_suite
    tr = traces[('paper', 'robust')]
    t, truth, w_phi = tr['t'], tr['b_inv_f_q'], tr['W_phi']
    m = t >= 300.0
    assert np.all(np.isfinite(truth[m])) and np.std(truth[m]) > 0.1   # the truth is logged
    ratio = math.sqrt(np.mean((w_phi[m] - truth[m]) ** 2) / np.mean(truth[m] ** 2))
    assert ratio <= 0.3, ratio                                         # measured 0.130
    assert ratio == pytest.approx(0.130, rel=0.05)                     # the README's figure


@pytest.mark.slow
def test_robust_raw_steps_and_the_envelope(robust_suite) -> None:
    results, _, _ = robust_suite
    assert results[('raw_steps', 'robust')]['overshoot'] <= 0.5
    for name in ('dive_from_surface', 'to_surface', 'raw_steps', 'prefiltered_steps'):
        # never above the envelope minimum (0.5 m; the dive starts there)
        assert results[(name, 'robust')]['z_min'] >= 0.5 - 1e-3, name


@pytest.mark.slow
def test_speed_1p2_is_reported_infeasible(robust_suite) -> None:
    """At 1.2 m/s the reference needs ~39 deg of pitch (> theta_max = 34 deg): reported."""
    results, _, _ = robust_suite
    m = results[('speed_1p2', 'robust')]
    assert m['infeasible'] > 50.0 and m['rms'] > 0.10
    assert results[('paper', 'robust')]['infeasible'] == 0.0


@pytest.mark.slow
def test_frozen_weights_still_predict_on_depth_steps() -> None:
    """Learn on the sinusoid, freeze W_hat and rho_hat, fly prefiltered depth steps."""
    log, trained, frozen = learning_transfer()
    assert log.meta['stopped_at'] is None
    rho = log.internal('rho_hat')
    k = int(np.searchsorted(log['t'], TRANSFER_SWITCH + 1.0))
    assert np.all(rho[k:] == rho[k])                                 # frozen
    assert trained <= 0.3 and frozen <= 0.5, (trained, frozen)   # measured 0.130, 0.359
    assert frozen == pytest.approx(0.359, rel=0.05)              # the README's figure
    assert approximation_ratio(log, TRANSFER_SWITCH + 20.0) == frozen


def test_case_file_errors_name_the_key(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\nscenario: {duration: 10.0}\nwindows: []\n')
    with pytest.raises(ParameterError, match=r"unknown key\(s\) \['windows'\]"):
        load_case(bad)
    bad.write_text('name: x\nreference: {kind: ramp}\n')
    with pytest.raises(ParameterError, match='reference.kind'):
        load_case(bad)
    bad.write_text('name: x\nreference: {kind: steps, steps: []}\n')
    with pytest.raises(ParameterError, match='at least one'):
        load_case(bad)
    with pytest.raises(ParameterError, match='unknown case'):
        load_cases(['no_such_case'])


def test_table_format_is_the_documented_one() -> None:
    """The header of doc/results.md is the one format_table prints."""
    m = {'rms': 0.02, 'max': 0.04, 'overshoot': math.nan, 'z_min': 7.0, 'clip': 0.3,
         'ratio': 0.13, 'infeasible': 0.0, 'diverged': 0.0}
    table = format_table({('paper', 'robust'): m}, ['paper'], ['robust'])
    head = table.splitlines()[0]
    assert head in RESULTS.read_text()
    assert re.search(r'\| paper \| robust \| 0\.0200 \| 0\.040 \| - \|', table)
