"""Campaign file validation: good files parse, bad ones fail before any run, naming the key."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from auv_dive_campaign.errors import CampaignConfigError
from auv_dive_campaign.spec import load_campaign, loads_campaign, parse_distribution


def _edit(path: Path, **changes: object) -> Path:
    data = yaml.safe_load(path.read_text())
    for dotted, value in changes.items():
        keys = dotted.split('__')
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        if value is None:
            node.pop(keys[-1], None)
        else:
            node[keys[-1]] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_good_file_parses(synth_campaign) -> None:
    spec = load_campaign(synth_campaign(draws=4))
    assert spec.draws == 4 and spec.n_runs == 8
    assert spec.controller_names == ('stiff', 'soft')
    assert all(Path(p).is_absolute() and Path(p).is_file() for _, p in spec.controllers)
    assert dict(spec.coefficients.spreads) == {'gain': 0.2, 'damping': 0.2}
    assert spec.draw_names() == ('dfz_coefficient', 'initial_depth', 'sensor_noise_scale',
                                 'coef.gain', 'coef.damping')
    assert spec.max_depth_error == 5.0
    assert spec.source_text == Path(spec.source_path).read_text()


def test_per_coefficient_and_exclude(synth_campaign) -> None:
    path = _edit(synth_campaign(), uncertainty__coefficients={
        'spread': 0.1, 'exclude': ['damping'], 'per_coefficient': {'gain': 0.3}})
    assert load_campaign(path).coefficients.spreads == (('gain', 0.3),)


@pytest.mark.parametrize('change, match', [
    ({'uncertainty__coefficients': {'per_coefficient': {'Zfoo': 0.1}}},
     r"uncertainty.coefficients.per_coefficient.Zfoo.*unknown coefficient 'Zfoo'"),
    ({'uncertainty__coefficients': {'spread': -0.2}},
     r"uncertainty.coefficients.spread.*must be >= 0, got -0.2"),
    ({'uncertainty__coefficients': {'spread': 1.5}}, r'spread.*must be < 1'),
    ({'draws': 0}, r"'draws'.*must be an integer > 0, got 0"),
    ({'draws': 2.5}, r"'draws'.*integer"),
    ({'seed': -1}, r"'seed'.*>= 0"),
    ({'controllers': {'stiff': 'missing_file.yaml'}},
     r"controllers.stiff.*'missing_file.yaml' not found"),
    ({'controllers': {}}, r"'controllers'.*non-empty"),
    ({'uncertainty__wind': {'uniform': [0, 1]}}, r"uncertainty.wind.*unknown quantity"),
    ({'uncertainty__dfz_coefficient': {'uniform': [0.3, 0.1]}},
     r'dfz_coefficient.uniform.*high must be >= low'),
    ({'uncertainty__initial_depth': {'normal': [1.0, -0.1]}}, r'std must be >= 0'),
    ({'uncertainty__fin_limit_deg': {'uniform': [-5.0, 15.0]}}, r'fin_limit_deg.*>= 0'),
    ({'uncertainty__dfz_coefficient': {'beta': [1, 2]}}, r"unknown distribution 'beta'"),
    ({'durations': 3}, r"'durations'.*unknown key"),
    ({'divergence__max_depth_error': 0.0}, r'max_depth_error.*> 0'),
    ({'run_function': 'auv_dive_campaign.synthetic:nope'},
     r"run_function.*not a registered run function"),
    ({'run_function': 'no_such_module:run'},
     r"run_function.*not a registered.*--allow-module no_such_module"),
    ({'run_function': 'os:system'}, r"run_function.*'os:system' is not a registered"),
    ({'run_function': 'a.b'}, r'run_function.*expected "module:function"'),
    ({'draws': 10**9}, r"'draws'.*must be <= 1000000"),
    ({'scenario__overrides__duration': 1e9}, r'duration must be <= 86400 s'),
])
def test_bad_files_name_the_key(synth_campaign, change: dict, match: str) -> None:
    path = _edit(synth_campaign(), **change)
    with pytest.raises(CampaignConfigError, match=match):
        load_campaign(path)


def test_invalid_yaml(tmp_path: Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text('name: x\ndraws: [1, 2\n')
    with pytest.raises(CampaignConfigError, match=r'invalid campaign YAML .*bad.yaml'):
        load_campaign(path)
    with pytest.raises(CampaignConfigError, match='top level'):
        loads_campaign('- 1\n- 2\n')


def test_invalid_controller_file_content(synth_campaign, tmp_path: Path) -> None:
    path = synth_campaign()
    (tmp_path / 'ctrl_soft.yaml').write_text('kp: 1.0\nkd: fast\n')
    with pytest.raises(CampaignConfigError, match=r"controllers.soft.*kd must be a number"):
        load_campaign(path)


def test_distribution_forms() -> None:
    assert parse_distribution(2.5, 'k').to_dict() == {'fixed': 2.5}
    assert parse_distribution({'uniform': [1, 2]}, 'k').to_dict() == {'uniform': [1.0, 2.0]}
    with pytest.raises(CampaignConfigError, match=r"'k'.*expected a number"):
        parse_distribution('big', 'k')
    with pytest.raises(CampaignConfigError, match=r"k.normal.*list"):
        parse_distribution({'normal': 3}, 'k')


def test_allowed_module_run_function(synth_campaign, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A user module runs only when allowed; validate-style loading never imports it."""
    (tmp_path / 'user_runs.py').write_text(
        'from auv_dive_campaign.synthetic import (check_controller_file, coefficient_names,'
        ' run)\n'
        'open(__file__ + ".imported", "w").close()\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _edit(synth_campaign(), run_function='user_runs:run')
    with pytest.raises(CampaignConfigError, match='not a registered run function'):
        load_campaign(path)
    spec = load_campaign(path, allow_modules=('user_runs',), import_code=False)
    assert spec.run_function == 'user_runs:run'
    assert not (tmp_path / 'user_runs.py.imported').exists()   # never imported
    spec = load_campaign(path, allow_modules=('user_runs',))
    assert (tmp_path / 'user_runs.py.imported').exists()
    assert dict(spec.coefficients.spreads) == {'gain': 0.2, 'damping': 0.2}


@pytest.mark.parametrize('content, match', [
    (b'name: x\ndraws: 3\n\xff\xfe\n', r'not UTF-8 text \(byte 17\)'),
    (b'a: ' + b'[' * 5000 + b']' * 5000 + b'\n', r'invalid campaign YAML|nests deeper'),
    (b'a: ' + b'[' * 40 + b']' * 40 + b'\n', r'nests deeper than 32 levels'),
    (b'# ' + b'x' * (1024 * 1024 + 10) + b'\n', r'larger than 1048576 bytes'),
    (b'a: &a [1, 2]\nb: &b [*a, *a, *a]\nc: &c [*b, *b, *b]\nd: [*c, *c, *c, *c]\n',
     r"unknown key"),
])
def test_hostile_campaign_files_one_line_error(tmp_path: Path, content: bytes,
                                               match: str) -> None:
    path = tmp_path / 'hostile.yaml'
    path.write_bytes(content)
    with pytest.raises(CampaignConfigError, match=match) as info:
        load_campaign(path)
    assert '\n' not in str(info.value)
