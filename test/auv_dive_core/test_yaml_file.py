"""read_yaml: parsed content, or the caller's error naming the file."""
from __future__ import annotations

from pathlib import Path

import pytest

from auv_dive_core.errors import ConfigError
from auv_dive_core.yaml_file import read_yaml


def test_reads_a_mapping(tmp_path: Path) -> None:
    f = tmp_path / 'a.yaml'
    f.write_text('k1: 2.0\nlist: [1, 2]\n')
    assert read_yaml(f, 'thing', ConfigError) == {'k1': 2.0, 'list': [1, 2]}


def test_missing_file_names_it(tmp_path: Path) -> None:
    f = tmp_path / 'missing.yaml'
    with pytest.raises(ConfigError, match=r'cannot read thing .*missing\.yaml'):
        read_yaml(f, 'thing', ConfigError)


def test_invalid_yaml_names_it_and_keeps_the_callers_type(tmp_path: Path) -> None:
    f = tmp_path / 'bad.yaml'
    f.write_text('k1: [1, 2\n')
    with pytest.raises(KeyError, match=r'invalid YAML in thing .*bad\.yaml'):
        read_yaml(f, 'thing', KeyError)
