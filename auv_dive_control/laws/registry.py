"""
The law registry: every module of this package that declares ``LAW_SPECS`` is a law.

Adding a law is adding one module here (with its :class:`LawSpec`) and one params file
``config/controller_<name>.yaml`` (``doc/adding-a-law.md``); nothing else names the laws.
:func:`law_names`, :func:`schema`, :func:`defaults` and :func:`validate` come from the
declarations, so CLIs (``--law`` choices), the launch file's choices and the node's ``law``
parameter follow. An unknown law name raises :class:`ParameterError` naming the known ones.
"""
from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.spec import ControllerParams, LawSpec, ParamSpec, coerce, flatten
from auv_dive_core.paths import config_path

__all__ = ['DEFAULT_LAW', 'law_names', 'law_spec', 'schema', 'defaults', 'validate',
           'params_file', 'refresh']

#: the law of a params dict without ``law``
DEFAULT_LAW = 'robust'

_PACKAGE = __name__.rpartition('.')[0]           # auv_dive_control.laws

# Any: the registry holds laws of different settings and state types.
_cache: dict[str, LawSpec[Any, Any]] | None = None
_schemas: dict[str, tuple[ParamSpec, ...]] = {}


def _discover() -> dict[str, LawSpec[Any, Any]]:
    """Import every module of the package and collect the ``LAW_SPECS`` they declare."""
    found: dict[str, LawSpec[Any, Any]] = {}
    where: dict[str, str] = {}
    package = sys.modules[_PACKAGE]
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.name.startswith('_'):
            continue
        # The registry is the one place that imports law modules by name: discovery.
        module = importlib.import_module(f'{_PACKAGE}.{info.name}')
        for spec in getattr(module, 'LAW_SPECS', ()):
            if not isinstance(spec, LawSpec):
                msg = f'{module.__name__}.LAW_SPECS holds {spec!r}, not a LawSpec'
                raise TypeError(msg)
            if spec.name in found:
                msg = (f'law {spec.name!r} is declared twice: in {where[spec.name]} and '
                       f'{module.__name__}')
                raise ValueError(msg)
            found[spec.name] = spec
            where[spec.name] = module.__name__
    if DEFAULT_LAW in found:                     # the default first, then by module
        found = {DEFAULT_LAW: found[DEFAULT_LAW],
                 **{k: v for k, v in found.items() if k != DEFAULT_LAW}}
    return found


def _registry() -> dict[str, LawSpec[Any, Any]]:
    global _cache
    if _cache is None:
        _cache = _discover()
    return _cache


def refresh() -> tuple[str, ...]:
    """Discover the laws again (after a law module was added); return the law names."""
    global _cache
    _cache = None
    _schemas.clear()
    return law_names()


def law_names() -> tuple[str, ...]:
    """Names of every registered law, the default (``robust``) first."""
    return tuple(_registry())


def law_spec(law: str) -> LawSpec[Any, Any]:
    """Return the declaration of ``law``; ParameterError naming the known laws if unknown."""
    reg = _registry()
    spec = reg.get(law) if isinstance(law, str) else None
    if spec is None:
        msg = f'law must be one of {tuple(reg)}, got {law!r}'
        raise ParameterError(msg)
    return spec


def schema(law: str) -> tuple[ParamSpec, ...]:
    """Return the parameter specs of ``law`` (first entry: ``law`` itself)."""
    hit = _schemas.get(law) if isinstance(law, str) else None
    if hit is None:
        spec = law_spec(law)
        head = ParamSpec('law', spec.name, str, 'control law', choices=law_names(),
                         read_only=True)
        hit = _schemas[law] = (head,) + spec.params
    return hit


def defaults(law: str) -> dict[str, Any]:
    """Return the shipped defaults of ``law`` as a flat dict (lists copied)."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default)
            for s in schema(law)}


def params_file(law: str) -> Path:
    """Return the law's shipped ROS params file (``config/controller_<law>.yaml``)."""
    return config_path(law_spec(law).params_file)


def validate(params: Mapping[str, Any], strict_types: bool = False) -> ControllerParams:
    """
    Check ``params`` against the schema of its ``law`` and return them validated.

    Parameters
    ----------
    params
        flat (dotted) or nested dict; ``law`` defaults to ``'robust'``; any other
        missing key takes that law's default.
    strict_types
        reject an integer where a double is expected (as ROS does).

    Raises
    ------
    ParameterError
        naming the offending parameter and its allowed range (or the known laws).

    """
    flat = flatten(params)
    law = flat.get('law', DEFAULT_LAW)
    specs = schema(law)
    by_name = {s.name: s for s in specs}
    for key in flat:
        if key not in by_name:
            msg = f"unknown parameter {key!r} for law {law!r} (known: {sorted(by_name)})"
            raise ParameterError(msg)
    values: dict[str, Any] = {}
    for spec in specs[1:]:
        raw = flat.get(spec.name, spec.default)
        values[spec.name] = coerce(spec, raw, strict_types and spec.name in flat)
    check = law_spec(law).check
    if check is not None:
        check(values)
    return ControllerParams(law, MappingProxyType(values))
