"""ament-style lint: pep257 docstrings on the package sources (tests excluded)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ['auv_dive_core', 'auv_dive_sim', 'auv_dive_control', 'auv_dive_ros', 'auv_dive_bag',
           'auv_dive_campaign', 'auv_dive_bringup']
# The pep257 convention plus ament_pep257's ignores of missing docstrings.
IGNORE = 'D100,D101,D102,D103,D104,D105,D106,D107'


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257() -> None:
    paths = [str(REPO / s) for s in SOURCES if (REPO / s).exists()]
    res = subprocess.run([sys.executable, '-m', 'pydocstyle', '--convention=pep257',
                          f'--add-ignore={IGNORE}', *paths],
                         capture_output=True, text=True)
    assert res.returncode == 0, f'pydocstyle found problems:\n{res.stdout}{res.stderr}'
