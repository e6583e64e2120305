"""The ``bag`` command: info, recover, replay-controller, report and error exits."""
from __future__ import annotations

from pathlib import Path

import pytest

from auv_dive_bag.cli import main

from .conftest import write_bag
from .test_replay import lockstep_bag  # noqa: F401  (module fixture)


def test_info(small_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['info', str(small_bag)]) == 0
    out = capsys.readouterr().out
    assert 'messages:   300' in out and '/reference/depth' in out and 'best_effort' in out
    assert 'scenario: unit-test' in out


def test_recover_and_info_of_unfinished(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    w = write_bag(tmp_path / 'run', n=100, chunk_size=1024, close=False)
    w.flush()
    assert main(['info', str(tmp_path / 'run')]) == 0
    assert 'UNFINISHED' in capsys.readouterr().out
    assert main(['recover', str(tmp_path / 'run')]) == 0
    assert 'recovered 150 messages' in capsys.readouterr().out
    assert main(['info', str(tmp_path / 'run')]) == 0
    assert '(finished)' in capsys.readouterr().out
    w._file.close()


def test_replay_and_report(lockstep_bag: Path, tmp_path: Path,  # noqa: F811
                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['replay-controller', str(lockstep_bag), '--tolerance', '1e-9']) == 0
    assert '1000 matched commands' in capsys.readouterr().out
    assert main(['report', str(lockstep_bag), '--out', str(tmp_path / 'r'),
                 '--transient', '5']) == 0
    out = capsys.readouterr().out
    assert 'RMS e_z (m)' in out and 'fig1_depth.png' in out


def test_errors_exit_2_with_message(small_bag: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['replay-controller', str(small_bag)]) == 2
    assert 'lacks topic(s) cmd/pitch_torque' in capsys.readouterr().err
    assert main(['info', str(tmp_path / 'none')]) == 2
    assert 'does not exist' in capsys.readouterr().err
