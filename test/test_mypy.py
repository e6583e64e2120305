"""mypy over every package with the config of setup.cfg (strict on the cores, layers 0-2):
zero errors. One test per module, so a failure names the module (and so its owner)."""
from __future__ import annotations

import functools
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ('auv_dive_core', 'auv_dive_control', 'auv_dive_sim', 'auv_dive_ros', 'auv_dive_bag',
            'auv_dive_campaign', 'auv_dive_bringup')
MODULES = sorted(str(p.relative_to(REPO)) for pkg in PACKAGES for p in (REPO / pkg).rglob('*.py'))
_LINE = re.compile(r'^(?P<path>[\w/]+\.py):\d+: error: ')


@functools.lru_cache(maxsize=1)
def _mypy() -> tuple[int, str]:
    res = subprocess.run([sys.executable, '-m', 'mypy', '--config-file', str(REPO / 'setup.cfg'),
                          '--no-error-summary', '--cache-dir', '/dev/null'],
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    return res.returncode, res.stdout + res.stderr


def _errors() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in _mypy()[1].splitlines():
        m = _LINE.match(line)
        if m:
            out.setdefault(m.group('path'), []).append(line)
    return out


def test_mypy_config_covers_every_package() -> None:
    cfg = (REPO / 'setup.cfg').read_text()
    files = re.search(r'^files = (.*)$', cfg, re.M)
    assert files is not None
    assert {f.strip() for f in files.group(1).split(',')} == set(PACKAGES)
    assert '[mypy-auv_dive_core.*,auv_dive_control.*,auv_dive_sim.*]' in cfg


def test_mypy_runs() -> None:
    code, text = _mypy()
    unparsed = [ln for ln in text.splitlines() if ln.strip() and not _LINE.match(ln)
                and ': note: ' not in ln]
    assert code in (0, 1) and not unparsed, text


@pytest.mark.parametrize('module', MODULES)
def test_mypy_clean(module: str) -> None:
    errors = _errors().get(module, [])
    assert not errors, '\n'.join(errors)


def test_every_error_is_in_a_listed_module() -> None:
    stray = {path for path in _errors() if path not in MODULES}
    assert not stray, f'mypy errors in modules no test lists: {sorted(stray)}'
