"""Tests of config file lookup without an ament environment."""
from __future__ import annotations

from pathlib import Path

import pytest

from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import config_dirs, config_path, resolve_config

REPO = Path(__file__).resolve().parents[2]


def test_config_path_without_ament(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    path = config_path('remus100.yaml')
    assert path.is_file() and path.name == 'remus100.yaml'
    assert path.read_text() == (REPO / 'config' / 'remus100.yaml').read_text()
    assert config_dirs()[-1] == REPO / 'config'


def test_missing_and_bad_names(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    with pytest.raises(ConfigError, match="'nope.yaml' not found in any of"):
        config_path('nope.yaml')
    with pytest.raises(ConfigError, match='bare file name'):
        config_path('../config/remus100.yaml')


def test_ament_prefix_without_the_package_falls_back(monkeypatch, tmp_path):
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert config_path('remus100.yaml').is_file()


def test_resolve_config_accepts_paths(tmp_path):
    own = tmp_path / 'mine.yaml'
    own.write_text('x: 1\n')
    assert resolve_config(own) == own
    assert resolve_config('remus100.yaml') == config_path('remus100.yaml')
    with pytest.raises(ConfigError, match='does not exist'):
        resolve_config(tmp_path / 'other.yaml')
