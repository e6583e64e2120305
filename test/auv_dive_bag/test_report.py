"""Report from a bag: run log rebuilt from topics, checked against a second decoder."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from auv_dive_bag.errors import MissingTopicsError
from auv_dive_bag.report import report, run_log_from_bag

from .test_replay import lockstep_bag  # noqa: F401  (module fixture)


def _mcap_decoded(bag: Path, topic: str) -> list:
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        return [m for _, _, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[topic])]


def test_run_log_matches_raw_messages(lockstep_bag: Path) -> None:  # noqa: F811
    log = run_log_from_bag(lockstep_bag)
    odom = _mcap_decoded(lockstep_bag, '/odom')
    cmd = _mcap_decoded(lockstep_bag, '/cmd/pitch_torque')
    ints = _mcap_decoded(lockstep_bag, '/controller/internals')
    names = ints[0].layout.dim[0].label.split(',')
    assert len(log) == len(odom) == 1000
    np.testing.assert_allclose(log['z'], [-m.pose.pose.position.z for m in odom], atol=1e-12)
    np.testing.assert_allclose(log['t'], [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                                          for m in odom], atol=1e-9)
    # base_link (FLU) command: tau = -torque.y
    np.testing.assert_allclose(log['tau_cmd'], [-m.wrench.torque.y for m in cmd], atol=0)
    e_z = np.array([m.data[names.index('e_z')] for m in ints])
    np.testing.assert_allclose(log['e_z'], e_z, atol=1e-12)
    np.testing.assert_allclose(log.internals, [list(m.data) for m in ints], atol=0)
    assert np.all(np.isfinite(log['b_inv_f_q']))
    assert log.meta['law'] == 'paper'


def test_report_table_and_plots(lockstep_bag: Path, tmp_path: Path) -> None:  # noqa: F811
    table, plots = report([lockstep_bag], tmp_path / 'plots', transient=5.0)
    log = run_log_from_bag(lockstep_bag)
    sel = log['t'] >= 5.0
    rms = float(np.sqrt(np.mean(log['e_z'][sel] ** 2)))
    row = next(line for line in table.splitlines() if line.startswith('RMS e_z'))
    assert float(row.split()[-1]) == pytest.approx(rms, rel=1e-3)
    assert {p.name for p in plots} >= {'fig1_depth.png', 'fig2_errors.png'}
    assert all(p.stat().st_size > 1000 for p in plots)


def test_report_names_missing_topics(small_bag: Path) -> None:
    with pytest.raises(MissingTopicsError, match='cmd/pitch_torque'):
        run_log_from_bag(small_bag)
