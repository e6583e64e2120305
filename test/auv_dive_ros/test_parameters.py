"""Params files the way the nodes check them: rcl's key matching, YAML types as ROS types
them, one-line errors for missing/malformed files, values rcl would drop silently, and
sections a namespace makes ROS ignore; then the same through real node processes."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from auv_dive_ros import parameters as rp
from auv_dive_ros.parameters import (CommandLine, NodeParam, ParamsFileError,
                                     check_file_value, key_matches, read_params_file)

DOUBLE = NodeParam('k1', 0.5, float, 'gain', 0.0, 10.0, '1/s', True)
INT = NodeParam('n', 3, int, 'count', 1, 100)
FLAG = NodeParam('on', False, bool, 'flag')
TEXT = NodeParam('mode', 'a', str, 'mode', choices=('a', 'b'))
VEC = NodeParam('v', [0.0, 0.0], list, 'vector', length=2)
NAMES = NodeParam('w', [''], tuple, 'names')


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize('key, fqn, applies', [
    ('/**', '/auv_dive_controller', True),
    ('/**', '/auv1/auv_dive_controller', True),
    ('auv_dive_controller', '/auv_dive_controller', True),
    ('auv_dive_controller', '/auv1/auv_dive_controller', False),   # ROS ignores it
    ('/auv_dive_controller', '/auv1/auv_dive_controller', False),
    ('/**/auv_dive_controller', '/auv1/auv_dive_controller', True),
    ('/**/auv_dive_controller', '/auv_dive_controller', True),
    ('/auv1/*', '/auv1/auv_dive_controller', True),
    ('/auv1/*', '/auv2/auv_dive_controller', False),
    ('/*/auv_dive_controller', '/a/b/auv_dive_controller', False),
    ('auv1/auv_dive_controller', '/auv1/auv_dive_controller', True),
])
def test_key_matches_like_rcl(key: str, fqn: str, applies: bool) -> None:
    assert key_matches(key, fqn) is applies


def test_yaml_types_as_ros_types_them() -> None:
    assert check_file_value(DOUBLE, 2.0) is None
    assert check_file_value(DOUBLE, '1e-05') is None         # YAML 1.1 text, rcl: double
    assert check_file_value(DOUBLE, 2) == 'k1 is a double: write 2.0, not 2'
    assert 'k1 must be a double, got string' in check_file_value(DOUBLE, 'abc')
    assert 'k1 must be in (0, 10] 1/s, got 0.0' in check_file_value(DOUBLE, 0.0)
    assert check_file_value(INT, 4) is None
    assert 'n must be an integer, got double 4.0' in check_file_value(INT, 4.0)
    assert 'n must be an integer, got bool' in check_file_value(INT, True)
    assert 'on must be true or false' in check_file_value(FLAG, 1)
    assert "mode must be one of ('a', 'b'), got 'c'" in check_file_value(TEXT, 'c')
    assert check_file_value(VEC, [1.0, 2.0]) is None
    assert 'decimal point' in check_file_value(VEC, [1, 2.0])
    assert 'v must have length 2' in check_file_value(VEC, [1.0])
    assert 'list of strings' in check_file_value(NAMES, [1])


def test_params_file_layout_errors_are_one_line(tmp_path: Path) -> None:
    cases = {
        'missing.yaml': None,
        'bad.yaml': 'n:\n  ros__parameters:\n    k1: [0.5\n',
        'list.yaml': '- a\n- b\n',
        'noros.yaml': 'n:\n  k1: 0.5\n',
        'extra.yaml': 'n:\n  ros__parameters:\n    k1: 0.5\n  other: 1\n',
    }
    messages = {}
    for name, text in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        with pytest.raises(ParamsFileError) as info:
            read_params_file(path)
        messages[name] = str(info.value)
        assert '\n' not in messages[name] and str(path) in messages[name]
    assert 'cannot read it (No such file or directory)' in messages['missing.yaml']
    assert 'not valid YAML at line 4' in messages['bad.yaml']
    assert 'must be a mapping of node names' in messages['list.yaml']
    assert "exactly one 'ros__parameters:'" in messages['noros.yaml']
    assert "exactly one 'ros__parameters:'" in messages['extra.yaml']
    assert read_params_file(_write(tmp_path, 'empty.yaml', '')) == ()
    [section] = read_params_file(_write(tmp_path, 'nested.yaml',
                                        "'/**':\n  ros__parameters:\n    a:\n      b: 1.0\n"))
    assert section.key == '/**' and dict(section.values) == {'a.b': 1.0}


def test_command_line_reads_ros_arguments() -> None:
    cmd = CommandLine.parse(['prog', 'x', '--ros-args', '-r', '__ns:=/auv1', '--params-file',
                             'a.yaml', '-p', 'k:=1.0', '--remap', 'n:__node:=other',
                             '--params-file', 'b.yaml', '--', '--params-file', 'c.yaml'])
    assert cmd.params_files == ['a.yaml', 'b.yaml']
    assert cmd.namespace == '/auv1' and cmd.node_name == 'other'
    with pytest.raises(ParamsFileError, match='needs a file name'):
        CommandLine.parse(['--ros-args', '--params-file'])


def test_check_node_refuses_bad_values_and_ignored_sections(tmp_path: Path) -> None:
    good = _write(tmp_path, 'good.yaml', "'/**':\n  ros__parameters:\n    k1: 0.7\n")
    # rcl merges the files and silently keeps 0.7 when a later value has another type.
    bad = _write(tmp_path, 'bad.yaml', 'auv_dive_controller:\n  ros__parameters:\n    k1: abc\n')
    specs = [DOUBLE, INT]
    CommandLine([str(good)]).check_node('/auv1/auv_dive_controller', specs)
    with pytest.raises(ParamsFileError, match=r"bad.yaml \[auv_dive_controller\]: k1 must be "
                                              r"a double, got string 'abc'"):
        CommandLine([str(good), str(bad)]).check_node('/auv_dive_controller', specs)
    # Under a namespace the plain-name section is ignored by ROS: refused, with the fix.
    with pytest.raises(ParamsFileError, match=r"section 'auv_dive_controller' does not apply "
                                              r"to /auv1/auv_dive_controller.*'/\*\*:'"):
        CommandLine([str(bad)]).check_node('/auv1/auv_dive_controller', specs)
    # ... unless something else in that file applies (a shared multi-node file).
    both = _write(tmp_path, 'both.yaml', "auv_dive_controller:\n  ros__parameters:\n    n: 4\n"
                  "'/**/auv_dive_controller':\n  ros__parameters:\n    n: 5\n")
    CommandLine([str(both)]).check_node('/auv1/auv_dive_controller', specs)
    ints = _write(tmp_path, 'ints.yaml', "'/**':\n  ros__parameters:\n    k1: 2\n")
    with pytest.raises(ParamsFileError, match='k1 is a double: write 2.0, not 2'):
        CommandLine([str(ints)]).check_node('/auv_dive_controller', specs)
    # Names of other schemas are left to them (and to the node's unknown-name check).
    other = _write(tmp_path, 'other.yaml', "'/**':\n  ros__parameters:\n    zz: 1\n")
    CommandLine([str(other)]).check_node('/auv_dive_controller', specs)


def test_written_params_files_read_back_with_their_types(tmp_path: Path) -> None:
    values = {'d': 2.0, 'tiny': 1e-5, 'big': 1e20, 'i': 3, 'b': True, 's': "it's",
              'dl': [0.0, -1.5], 'sl': ['odom:2', '/clock'], 'dotted.name': 0.25}
    path = rp.write_params_file(tmp_path / 'p.yaml', '/**', values, header='two\nlines')
    text = path.read_text()
    assert text.startswith('# two\n# lines\n') and "'/**':" in text
    [section] = read_params_file(path)
    assert dict(section.values) == values
    assert yaml.safe_load(text)['/**']['ros__parameters']['tiny'] == 1e-5
    assert isinstance(yaml.safe_load(text)['/**']['ros__parameters']['d'], float)


def _node(module: str, ros_args: list[str], env: dict[str, str],
          timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', module, '--ros-args', *ros_args], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
def test_nodes_refuse_bad_params_files_with_one_line(tmp_path: Path, ros_env: dict,
                                                     config_dir: Path) -> None:
    robust = str(config_dir / 'controller_robust.yaml')
    bad = _write(tmp_path, 'bad.yaml', 'auv_dive_controller:\n  ros__parameters:\n    k1: abc\n')
    ints = _write(tmp_path, 'ints.yaml', "'/**':\n  ros__parameters:\n    rate_hz: 50\n")
    broken = _write(tmp_path, 'broken.yaml', 'x:\n  ros__parameters:\n    k: [1\n')
    plain = _write(tmp_path, 'plain.yaml', 'auv_dive_controller:\n  ros__parameters:\n'
                                           '    k1: 0.5\n')
    cases = [
        ('auv_dive_control.node', ['--params-file', str(tmp_path / 'missing.yaml')],
         'cannot read it'),
        ('auv_dive_sim.node', ['--params-file', str(broken)], 'not valid YAML at line 4'),
        ('auv_dive_control.node', ['--params-file', robust, '--params-file', str(bad)],
         "k1 must be a double, got string 'abc'"),
        ('auv_dive_control.node', ['--params-file', str(ints)],
         'rate_hz is a double: write 50.0, not 50'),
        ('auv_dive_control.node', ['-p', 'rate_hz:=50'], 'write doubles with a decimal point'),
        ('auv_dive_control.node', ['-r', '__ns:=/auv1', '--params-file', str(plain)],
         "does not apply to /auv1/auv_dive_controller"),
        ('auv_dive_sim.node', ['-p', 'wait_for_subscribers:=[]'], "write ['']"),
    ]
    for module, args, expected in cases:
        res = _node(module, args, ros_env)
        out = res.stdout + res.stderr
        assert res.returncode == 1, (args, out)
        errors = [line for line in out.splitlines() if line.startswith('error: ')]
        assert len(errors) == 1 and expected in errors[0], (args, out)
        assert 'Traceback' not in out, out


def _is_ros_params_file(path: Path) -> bool:
    """A ROS 2 params file: node keys each holding ros__parameters (not vehicle/scenario)."""
    tree = yaml.safe_load(path.read_text())
    return isinstance(tree, dict) and bool(tree) and all(
        isinstance(v, dict) and 'ros__parameters' in v for v in tree.values())


SHIPPED_PARAMS = [p for p in sorted((Path(__file__).resolve().parents[2] / 'config')
                                    .glob('*.yaml')) if _is_ros_params_file(p)]


def test_the_shipped_params_files_are_found() -> None:
    names = {p.name for p in SHIPPED_PARAMS}
    assert {'simulator.yaml', 'recorder.yaml', 'controller_robust.yaml'} <= names
    assert 'remus100.yaml' not in names


@pytest.mark.parametrize('path', SHIPPED_PARAMS, ids=lambda p: p.name)
def test_shipped_params_files_apply_under_any_namespace(path: Path) -> None:
    """Each shipped ROS 2 params file reaches its node in the root and under /auv1."""
    node = {'simulator.yaml': 'auv_dive_simulator',
            'recorder.yaml': 'auv_dive_recorder'}.get(path.name, 'auv_dive_controller')
    sections = rp.read_params_file(path)
    for fqn in (f'/{node}', f'/auv1/{node}', f'/fleet/auv2/{node}'):
        applied = [s for s in sections if rp.key_matches(s.key, fqn)]
        assert applied and all(s.values for s in applied), (path.name, fqn)
