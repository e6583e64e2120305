"""Build the package with colcon into a temporary tree and check what it installs."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ('simulator', 'controller', 'controller_lifecycle', 'dive', 'recorder', 'player',
               'bag', 'campaign',
               'headless')


@pytest.fixture(scope='module')
def install_tree(tmp_path_factory) -> Path:
    colcon = shutil.which('colcon', path=str(Path(sys.executable).parent)) or \
        shutil.which('colcon')
    if colcon is None:
        pytest.fail('colcon is not installed (requirements-test.txt: colcon-common-extensions)')
    base = tmp_path_factory.mktemp('colcon')
    env = dict(os.environ)
    env.pop('AMENT_PREFIX_PATH', None)
    res = subprocess.run(
        [colcon, '--log-base', str(base / 'log'), 'build', '--base-paths', str(REPO),
         '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
         '--event-handlers', 'console_direct-', 'console_cohesion-'],
        cwd=base, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, f'colcon build failed:\n{res.stdout}\n{res.stderr}'
    return base / 'install' / 'auv_dive'


def test_install_tree_layout(install_tree):
    share = install_tree / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'auv_dive').is_file()
    assert (share / 'auv_dive' / 'package.xml').is_file()
    installed = {p.name for p in (share / 'auv_dive' / 'config').glob('*.yaml')}
    assert {'remus100.yaml', 'simulator.yaml'} <= installed
    assert installed == {p.name for p in (REPO / 'config').glob('*.yaml')}
    assert (share / 'auv_dive' / 'launch' / 'dive.launch.py').is_file()
    for name in EXECUTABLES:
        exe = install_tree / 'lib' / 'auv_dive' / name
        assert exe.is_file() and os.access(exe, os.X_OK), f'missing executable {exe}'


def test_config_path_finds_the_install_tree(install_tree, monkeypatch):
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(install_tree))
    code = ('from auv_dive_core.paths import config_path; '
            "print(config_path('remus100.yaml'))")
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')])
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    found = Path(res.stdout.strip())
    assert found == install_tree / 'share' / 'auv_dive' / 'config' / 'remus100.yaml'
    # and without AMENT_PREFIX_PATH the same file comes from the venv or the source tree
    env.pop('AMENT_PREFIX_PATH')
    res = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert Path(res.stdout.strip()).read_text() == found.read_text()
