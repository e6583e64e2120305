"""
What a law is made of: its parameters, its inputs and its declaration.

:class:`ParamSpec` (one parameter), :class:`LawInputs` (what a law sees at one step) and
:class:`LawSpec` (the declaration the registry finds). A law is an explicit-state update
in the shape python-control gives its systems::

    step(settings, state, inputs, dt, xp) -> (new_state, tau, internals)

``settings`` is the validated parameters unpacked once into the law's own typed value
(built by ``LawSpec.settings(params, xp)``), ``state`` an immutable value (a NamedTuple
of per-vehicle values, never modified in place), ``inputs`` a :class:`LawInputs`, ``dt``
the control period (s) and ``xp`` the array backend (:mod:`auv_dive_core.backend`):
``SCALAR`` for one vehicle (per-vehicle values are Python floats) or ``batch(n)`` (``(n,)``
arrays, vectors ``(k, n)``). ``tau`` is the commanded pitch torque (N m, FRD, + nose up)
and ``internals`` a tuple of per-vehicle values ordered as ``LawSpec.internal_names``.
The scalar and the batch controllers (:mod:`auv_dive_control.laws.facade`) both run
that one function.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Generic, Mapping, NamedTuple, TypeVar

import numpy as np

from auv_dive_control.errors import ParameterError
from auv_dive_core.backend import ArrayNamespace, Num, V

__all__ = ['ParamSpec', 'ControllerParams', 'LawInputs', 'LawSpec', 'StepResult', 'flatten',
           'coerce', 'float_param', 'positive', 'nonnegative', 'with_defaults']

_INF = math.inf


@dataclass(frozen=True)
class ParamSpec:
    """
    One controller parameter.

    Attributes
    ----------
    name
        dotted name (ROS parameter name).
    default
        default value (a float is written ``2.0`` in YAML).
    type
        ``float``, ``int``, ``bool``, ``str`` or ``list`` (list of floats).
    description
        one line for the ROS ParameterDescriptor.
    min
        lower bound (inclusive unless ``min_exclusive``), ``-inf`` if none.
    max
        upper bound (inclusive), ``inf`` if none.
    unit
        SI unit text ('' if dimensionless).
    min_exclusive
        the bound is ``> min`` rather than ``>= min``.
    choices
        allowed values for ``str``/``int`` parameters.
    length
        required length for ``list`` parameters.
    read_only
        cannot change on a running controller (needs a restart).

    """

    name: str
    # Any: the default's type is the one named by ``type`` (float, int, bool, str, list)
    default: Any
    type: type
    description: str
    min: float = -_INF
    max: float = _INF
    unit: str = ''
    min_exclusive: bool = False
    choices: tuple[Any, ...] | None = None
    length: int | None = None
    read_only: bool = False

    def range_text(self) -> str:
        """Human-readable allowed range, e.g. ``(0, inf)`` or ``one of ('a', 'b')``."""
        if self.choices is not None:
            return f'one of {self.choices}'
        lo = '(' if self.min_exclusive else '['
        hi = ']' if math.isfinite(self.max) else ')'
        return f'{lo}{self.min:g}, {self.max:g}{hi}'


@dataclass(frozen=True)
class ControllerParams:
    """Validated parameters of one law: ``law`` and a read-only name -> value mapping."""

    law: str
    # Any: a parameter's value has the type its ParamSpec declares
    values: Mapping[str, Any]

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def as_dict(self) -> dict[str, Any]:
        """Return a plain (flat, dotted) copy including ``law``."""
        out: dict[str, Any] = {'law': self.law}
        out.update({k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in self.values.items()})
        return out


def float_param(name: str, default: float, desc: str, unit: str = '', lo: float = -_INF,
                hi: float = _INF, excl: bool = False) -> ParamSpec:
    """Declare a double parameter in ``[lo, hi]`` (``(lo, hi]`` with ``excl``)."""
    return ParamSpec(name, float(default), float, desc, lo, hi, unit, excl)


def positive(name: str, default: float, desc: str, unit: str = '') -> ParamSpec:
    """Declare a double parameter > 0."""
    return float_param(name, default, desc, unit, 0.0, _INF, True)


def nonnegative(name: str, default: float, desc: str, unit: str = '') -> ParamSpec:
    """Declare a double parameter >= 0."""
    return float_param(name, default, desc, unit, 0.0, _INF, False)


def with_defaults(specs: tuple[ParamSpec, ...], new: Mapping[str, Any]
                  ) -> tuple[ParamSpec, ...]:
    """Return ``specs`` with the defaults in ``new`` (every key must be a spec's name)."""
    unknown = set(new) - {s.name for s in specs}
    if unknown:
        msg = f'defaults for unknown parameters {sorted(unknown)}'
        raise KeyError(msg)
    return tuple(replace(s, default=new[s.name]) if s.name in new else s for s in specs)


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested dicts into dotted names, as ROS 2 does for parameter files."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_number(spec: ParamSpec, name: str, v: float) -> None:
    if not math.isfinite(v):
        msg = f'{name} must be finite, allowed {spec.range_text()}, got {v}'
        raise ParameterError(msg)
    low_bad = v <= spec.min if spec.min_exclusive else v < spec.min
    if low_bad or v > spec.max:
        op = '>' if spec.min_exclusive else '>='
        msg = (f'{name} must be {op} {spec.min:g} and <= {spec.max:g} '
               f'(allowed {spec.range_text()} {spec.unit}), got {v}').replace(' )', ')')
        raise ParameterError(msg)


def coerce(spec: ParamSpec, value: Any, strict: bool) -> Any:
    """
    Check ``value`` against ``spec`` and return it in the spec's type (lists as tuples).

    ``strict`` rejects an integer where a double is expected (as ROS does).

    Raises
    ------
    ParameterError
        naming the parameter and its allowed range or values.

    """
    name = spec.name
    if spec.type is bool:
        if not isinstance(value, bool):
            msg = f'{name} must be a bool (true/false), got {value!r}'
            raise ParameterError(msg)
        return value
    if spec.type is str:
        if not isinstance(value, str) or value not in (spec.choices or (value,)):
            msg = f'{name} must be {spec.range_text()}, got {value!r}'
            raise ParameterError(msg)
        return value
    if spec.type is int:
        if not isinstance(value, int) or isinstance(value, bool) or (
                spec.choices is not None and value not in spec.choices):
            msg = f'{name} must be an integer, {spec.range_text()}, got {value!r}'
            raise ParameterError(msg)
        return value
    if spec.type is float:
        if not _is_number(value) or (strict and not isinstance(value, float)):
            hint = ' (write doubles with a decimal point, e.g. 2.0)' if _is_number(value) else ''
            msg = f'{name} must be a double{hint}, got {value!r}'
            raise ParameterError(msg)
        v = float(value)
        _check_number(spec, name, v)
        return v
    # list of doubles
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        msg = f'{name} must be a list of {spec.length} doubles, got {value!r}'
        raise ParameterError(msg)
    items = list(value)
    if len(items) != spec.length:
        msg = f'{name} must have length {spec.length}, got {len(items)}'
        raise ParameterError(msg)
    out = []
    for i, item in enumerate(items):
        if not _is_number(item) or (strict and not isinstance(item, float)):
            msg = f'{name}[{i}] must be a double, got {item!r}'
            raise ParameterError(msg)
        v = float(item)
        _check_number(spec, f'{name}[{i}]', v)
        out.append(v)
    return tuple(out)


class LawInputs(NamedTuple, Generic[V]):
    """
    What a law sees at one control instant (per-vehicle values of the backend).

    Scalar backend: floats and (6,) arrays; batch backend: (n,) and (6, n) arrays (the
    reference is broadcast to (n,)). New inputs are appended with defaults.

    Attributes
    ----------
    z
        measured depth, m (NED, + down).
    roll, theta
        Euler angles phi, theta, rad.
    u, w, q
        surge and heave speed over ground (m/s), pitch rate (rad/s): ``nu[0], nu[2], nu[4]``.
    z_dot
        measured depth rate, m/s.
    nu
        body velocity ``[u, v, w, p, q, r]``, (6,) or (6, n); a fresh array the law may
        keep in its state.
    z_d, z_d_dot, z_d_ddot
        reference depth and its rates, m, m/s, m/s^2.
    tau_achieved
        pitch torque the fins made over the last period, N m, or None when unknown.
    frozen
        adaptation (estimates, integrators) held this step; filters keep running.
    z_min, z_max
        the depth envelope in force, m (``-inf``/``inf``: none), from the runtime's
        reference stage (:class:`auv_dive_control.reference.ShapedReference`); the laws'
        pitch barrier keeps the vehicle inside it.
    z_d_shift
        requested minus governed depth, m: how far the reference stage had to move the
        reference (the laws' infeasibility report).

    """

    z: V
    roll: V
    theta: V
    u: V
    w: V
    q: V
    z_dot: V
    nu: np.ndarray
    z_d: V
    z_d_dot: V
    z_d_ddot: V
    tau_achieved: V | None = None
    frozen: bool = False
    z_min: V | float = -_INF
    z_max: V | float = _INF
    z_d_shift: V | float = 0.0


S = TypeVar('S')
X = TypeVar('X')

#: what a step returns: (new state, commanded torque, internals); an internal may be a
#: plain float (or bool) shared by every vehicle of a batch
StepResult = tuple[X, Num, tuple[Num, ...]]


@dataclass(frozen=True)
class LawSpec(Generic[S, X]):
    """
    The declaration of one law, found by the registry in a module's ``LAW_SPECS``.

    Attributes
    ----------
    name
        law name (the ``law`` parameter).
    description
        one line for CLIs and docs.
    params
        the law's parameters with their defaults (``law`` itself is added by the
        registry).
    settings
        ``(params, xp) -> S``: validated parameters to the law's typed settings (may hold
        precomputed constants and scratch buffers for the backend ``xp``; never state).
    initial
        ``(settings, xp) -> X``: the state at start and after ``reset()``.
    step
        ``(settings, state, inputs, dt, xp) -> (new_state, tau, internals)``.
    internal_names
        names of the internals ``step`` returns, in order.
    check
        optional cross-parameter check of the validated values; raises ParameterError.
    retune
        optional ``(settings, state, xp) -> state``: bring a live state into new settings
        (e.g. re-project an estimate into shrunk bounds) on a parameter update.
    params_file
        the shipped ROS params file, a name in ``config/`` (default
        ``controller_<name>.yaml``).
    max_period
        optional ``settings -> float``: the longest control period (s) the law supports
        with these settings (``step`` raises ValueError beyond it); default unlimited.

    """

    name: str
    description: str
    params: tuple[ParamSpec, ...]
    # Any: one LawSpec serves both backends; the law's functions are generic in the
    # per-vehicle type V (float or np.ndarray) and mypy checks them for each.
    settings: Callable[[ControllerParams, ArrayNamespace[Any]], S]
    initial: Callable[[S, ArrayNamespace[Any]], X]
    step: Callable[[S, X, LawInputs[Any], float, ArrayNamespace[Any]], StepResult[X]]
    internal_names: tuple[str, ...]
    check: Callable[[Mapping[str, Any]], None] | None = None
    retune: Callable[[S, X, ArrayNamespace[Any]], X] | None = None
    params_file: str = field(default='')
    max_period: Callable[[S], float] | None = None

    def __post_init__(self) -> None:
        if not self.params_file:
            object.__setattr__(self, 'params_file', f'controller_{self.name}.yaml')
        names = [p.name for p in self.params]
        if len(set(names)) != len(names) or 'law' in names:
            msg = f'law {self.name!r}: parameter names must be unique and not "law": {names}'
            raise ValueError(msg)
        if len(set(self.internal_names)) != len(self.internal_names):
            msg = f'law {self.name!r}: internal names must be unique: {self.internal_names}'
            raise ValueError(msg)
