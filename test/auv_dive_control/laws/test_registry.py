"""The law registry: discovery, schemas, and one error for an unknown law everywhere."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Iterator

import pytest

import auv_dive_control.laws as laws_pkg
from auv_dive_control import params as cparams
from auv_dive_control.errors import ParameterError
from auv_dive_control.laws import (ControllerParams, LawSpec, defaults, law_names, law_spec,
                                   make_batch_controller, make_controller, params_file,
                                   refresh, schema, validate)
from auv_dive_control.laws.spec import positive

CONFIG = Path(__file__).resolve().parents[3] / 'config'
KNOWN = ('robust', 'paper', 'backstepping', 'pid')


def test_every_law_is_found_default_first() -> None:
    assert set(law_names()) == set(KNOWN) and law_names()[0] == 'robust'
    assert cparams.LAWS == law_names()
    for law in law_names():
        spec = law_spec(law)
        assert spec.name == law and spec.description
        head = schema(law)[0]
        assert head.name == 'law' and head.default == law and head.read_only
        assert head.choices == law_names()
        assert params_file(law).name == f'controller_{law}.yaml' and params_file(law).is_file()
        assert validate(cparams.load_params_file(params_file(law)), strict_types=True).law \
            == law


_UNKNOWN = r"law must be one of \('robust', 'paper', 'backstepping', 'pid'\), got 'lqr'"


@pytest.mark.parametrize('call', [
    lambda: validate({'law': 'lqr'}),
    lambda: cparams.validate({'law': 'lqr'}),
    lambda: make_controller({'law': 'lqr'}),
    lambda: make_controller(ControllerParams('lqr', {})),     # no fall-through to pid
    lambda: make_batch_controller({'law': 'lqr'}, 2),
    lambda: make_batch_controller(ControllerParams('lqr', {}), 2),
    lambda: schema('lqr'),
    lambda: cparams.schema('lqr'),
    lambda: defaults('lqr'),
    lambda: law_spec('lqr'),
    lambda: params_file('lqr'),
])
def test_an_unknown_law_is_an_error_naming_the_known_ones(call) -> None:
    with pytest.raises(ParameterError, match=_UNKNOWN):
        call()


def test_a_non_string_law_is_rejected() -> None:
    with pytest.raises(ParameterError, match="law must be one of .*, got 3"):
        validate({'law': 3})


@pytest.fixture
def extra_laws(tmp_path: Path) -> Iterator[Path]:
    """A directory that is part of the laws package for one test, then forgotten."""
    laws_pkg.__path__.append(str(tmp_path))
    before = set(sys.modules)
    try:
        yield tmp_path
    finally:
        laws_pkg.__path__.remove(str(tmp_path))
        for name in set(sys.modules) - before:
            if name.startswith('auv_dive_control.laws.'):
                del sys.modules[name]
        refresh()


_MODULE = '''
from auv_dive_control.laws import pid
from auv_dive_control.laws.spec import LawSpec
LAW_SPECS = (LawSpec({name!r}, 'a copy of pid', pid.PID_PARAMS, pid.settings, pid.initial,
                     pid.step, pid.PID_INTERNALS),)
'''


def test_a_new_module_is_discovered_and_an_underscore_one_is_not(extra_laws: Path) -> None:
    (extra_laws / 'pid_copy.py').write_text(_MODULE.format(name='pid_copy'))
    (extra_laws / '_hidden.py').write_text(_MODULE.format(name='hidden'))
    assert 'pid_copy' in refresh() and 'hidden' not in law_names()
    assert schema('robust')[0].choices == law_names()
    c = make_controller({'law': 'pid_copy'})
    assert c.internal_names == make_controller({'law': 'pid'}).internal_names


def test_a_law_declared_twice_is_an_error(extra_laws: Path) -> None:
    (extra_laws / 'pid_again.py').write_text(_MODULE.format(name='pid'))
    with pytest.raises(ValueError, match="law 'pid' is declared twice: in "
                                         "auv_dive_control.laws.pid and .*pid_again"):
        refresh()


def test_law_specs_must_hold_law_specs(extra_laws: Path) -> None:
    (extra_laws / 'broken.py').write_text("LAW_SPECS = ('pid',)\n")
    with pytest.raises(TypeError, match=r"broken.LAW_SPECS holds 'pid', not a LawSpec"):
        refresh()


def test_a_law_spec_checks_its_names() -> None:
    pid = law_spec('pid')
    with pytest.raises(ValueError, match='parameter names must be unique'):
        LawSpec('x', 'x', (positive('a', 1.0, 'a'), positive('a', 2.0, 'a')), pid.settings,
                pid.initial, pid.step, pid.internal_names)
    with pytest.raises(ValueError, match='internal names must be unique'):
        LawSpec('x', 'x', (), pid.settings, pid.initial, pid.step, ('e', 'e'))
    assert LawSpec('x', 'x', (), pid.settings, pid.initial, pid.step,
                   ()).params_file == 'controller_x.yaml'
