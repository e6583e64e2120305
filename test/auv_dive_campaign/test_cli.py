"""Command line: run, resume, report, validate; bad input exits 2 naming the key."""
from __future__ import annotations

from pathlib import Path

import yaml

from auv_dive_campaign import storage
from auv_dive_campaign.cli import main


def test_run_resume_report(synth_campaign, tmp_path: Path, capsys) -> None:
    path = synth_campaign(draws=4)
    out = tmp_path / 'out'
    assert main(['run', str(path), '--out', str(out), '--backend', 'local', '--workers', '2',
                 '--max-runs', '3', '--no-progress']) == 0
    assert 'incomplete' in capsys.readouterr().out
    assert main(['run', str(path), '--out', str(out), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert '8/8 stored' in text and '| soft |' in text
    assert storage.read_results(out).num_rows == 8
    assert main(['report', str(out), '--no-plot']) == 0
    assert 'paired draws: 4 of 4' in capsys.readouterr().out
    assert main(['validate', str(path)]) == 0
    assert '4 draws x 2 controllers = 8 runs' in capsys.readouterr().out


def test_bad_file_exits_2_before_running(synth_campaign, tmp_path: Path, capsys) -> None:
    path = synth_campaign()
    data = yaml.safe_load(path.read_text())
    data['draws'] = 0
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / 'never'
    assert main(['run', str(path), '--out', str(out), '--no-progress']) == 2
    assert "campaign key 'draws': must be an integer > 0, got 0" in capsys.readouterr().err
    assert not out.exists()
    assert main(['run', str(synth_campaign()), '--out', str(out), '--workers', '0']) == 2
    assert '--workers must be > 0' in capsys.readouterr().err
    assert main(['report', str(tmp_path / 'nothing')]) == 2
    assert 'cannot read campaign manifest' in capsys.readouterr().err
