"""Parameter schema, validation, ROS 2 params files."""
from __future__ import annotations

from pathlib import Path

import pytest

from auv_dive_control.errors import ParameterError
from auv_dive_control.params import (LAWS, defaults, load_params_file, schema, to_ros_yaml,
                                     validate)

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize('law', LAWS)
def test_shipped_files_validate_strictly_and_match_defaults(law: str) -> None:
    flat = load_params_file(CONFIG / f'controller_{law}.yaml')
    p = validate(flat, strict_types=True)
    assert p.law == law
    expect = dict(defaults(law))
    if law == 'pid':    # shipped with the depth filter; schema default false = old baseline
        assert expect['z_filter.enabled'] is False
        expect['z_filter.enabled'] = True
    assert p.as_dict() == expect


def test_paper_defaults_are_43() -> None:
    v = validate({'law': 'paper'}).values
    assert (v['k1'], v['k2'], v['k3']) == (2.0, 3.0, 2.0)
    assert (v['sigma1'], v['sigma2'], v['sigma3']) == (1.0, 1.0, 1.0)
    assert v['adapt.alpha'] == (0.005,) * 5 and v['adapt.gamma'] == (0.02,) * 5
    assert v['adapt.L0'] == (0.0,) * 5 and v['adapt.leakage_sign'] == -1
    assert (v['w.gamma'], v['w.leak'], v['w.init']) == (0.02, 0.005, 0.0)
    assert v['gain_term'] == 'L4'


@pytest.mark.parametrize('key,value,match', [
    ('k1', -1.0, r'k1 must be > 0'),
    ('k3', 0.0, r'k3 must be > 0'),
    ('sigma2', 0.0, r'sigma2 must be > 0'),
    ('k2', float('nan'), r'k2 must be finite'),
    ('adapt.alpha', [0.1, 0.1, -0.1, 0.1, 0.1], r'adapt\.alpha\[2\] must be >= 0'),
    ('adapt.gamma', [0.1, 0.0, 0.1, 0.1, 0.1], r'adapt\.gamma\[1\] must be > 0'),
    ('adapt.gamma', [0.1, 0.1], r'adapt\.gamma must have length 5'),
    ('w.gamma', 'big', r'w\.gamma must be a double'),
    ('projection', 1, r'projection must be a bool'),
    ('derivatives', 'exact', r"derivatives must be one of \('nominal', 'filter'\)"),
    ('adapt.leakage_sign', 0, r'adapt\.leakage_sign must be an integer'),
    ('theta_max', 2.0, r'theta_max must be > 0 and <= 1\.5708'),
    ('kp_z', 1.0, r"unknown parameter 'kp_z' for law 'robust'"),
    ('rho.init', 100.0, r'rho\.init must lie in'),
])
def test_invalid_values_are_rejected_naming_the_parameter(key, value, match) -> None:
    with pytest.raises(ParameterError, match=match):
        validate({'law': 'robust', key: value})


def test_bad_law_and_int_for_double() -> None:
    with pytest.raises(ParameterError, match='law must be one of'):
        validate({'law': 'lqr'})
    assert validate({'law': 'pid', 'kp_z': 1})['kp_z'] == 1.0
    with pytest.raises(ParameterError, match=r'kp_z must be a double \(write doubles'):
        validate({'law': 'pid', 'kp_z': 1}, strict_types=True)


def test_params_file_sections_and_errors(tmp_path: Path) -> None:
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    law: pid\n    kp_z: 0.5\n'
                 'auv_dive_controller:\n  ros__parameters:\n    kp_z: 0.7\n'
                 '    theta_max: 0.4\n')
    flat = load_params_file(f)
    assert flat == {'law': 'pid', 'kp_z': 0.7, 'theta_max': 0.4}
    nested = tmp_path / 'n.yaml'
    nested.write_text('auv_dive_controller:\n  ros__parameters:\n    law: robust\n'
                      '    w:\n      gamma: 0.1\n')
    assert validate(load_params_file(nested))['w.gamma'] == 0.1
    bad = tmp_path / 'bad.yaml'
    bad.write_text('auv_dive_controller: [unclosed\n')
    with pytest.raises(ParameterError, match='invalid YAML'):
        load_params_file(bad)
    other = tmp_path / 'other.yaml'
    other.write_text('some_node:\n  ros__parameters:\n    law: pid\n')
    with pytest.raises(ParameterError, match="no 'auv_dive_controller'"):
        load_params_file(other)
    with pytest.raises(ParameterError, match='cannot read'):
        load_params_file(tmp_path / 'missing.yaml')


def test_ros_yaml_round_trip(tmp_path: Path) -> None:
    p = validate({'law': 'robust', 'k1': 0.7, 'adapt.gamma': [0.1, 0.2, 0.3, 0.4, 0.5]})
    f = tmp_path / 'r.yaml'
    f.write_text(to_ros_yaml(p))
    assert validate(load_params_file(f), strict_types=True) == p


def test_schema_specs_are_complete() -> None:
    for law in LAWS:
        specs = schema(law)
        assert specs[0].name == 'law' and specs[0].read_only
        for s in specs:
            assert s.description and isinstance(s.default, s.type)
