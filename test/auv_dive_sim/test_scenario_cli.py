"""The headless entry point writes the table and figures."""
from __future__ import annotations

from pathlib import Path

import pytest

from auv_dive_sim.scenario_cli import main


def test_cli_short_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc = main(['--out', str(tmp_path), '--duration', '20',
               '--only', 'robust/fins', 'pid/fins'])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'RMS e_z (m)' in out and 'robust/fins' in out and 'pid/fins' in out
    assert (tmp_path / 'metrics.txt').read_text().count('RMS e_z') == 1
    for name in ('fig1_depth.png', 'fig2_errors.png', 'fig3_nn_robust_fins.png',
                 'fig4_weights_robust_fins.png', 'robust_fins.npz', 'pid_fins.npz'):
        assert (tmp_path / name).stat().st_size > 0


def test_cli_bad_scenario(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: submarine\n')
    assert main(['--out', str(tmp_path), '--scenario', str(bad)]) == 2
    assert 'model must be one of' in capsys.readouterr().err
