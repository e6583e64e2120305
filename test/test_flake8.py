"""ament-style lint: flake8 at 99 columns over the package sources."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ['auv_dive_core', 'auv_dive_sim', 'auv_dive_control', 'auv_dive_ros', 'auv_dive_bag',
           'auv_dive_campaign', 'auv_dive_bringup', 'bench', 'launch', 'test', 'setup.py']


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8() -> None:
    paths = [str(REPO / s) for s in SOURCES if (REPO / s).exists()]
    res = subprocess.run([sys.executable, '-m', 'flake8', '--config', str(REPO / 'setup.cfg'),
                          *paths], capture_output=True, text=True)
    assert res.returncode == 0, f'flake8 found problems:\n{res.stdout}{res.stderr}'
