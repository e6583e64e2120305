"""
Parameter schema, validation and ROS 2 params-file loading for every control law.

Each law has a tuple of :class:`ParamSpec`; nested YAML groups become dotted names
(``filter.omega_theta``), as they do for ROS parameters. :func:`validate` turns a plain
dict (flat dotted keys or nested dicts; missing keys take the law's defaults) into a
read-only :class:`ControllerParams`, raising :class:`ParameterError` that names the
parameter and its allowed range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping


from auv_dive_control.errors import ParameterError
from auv_dive_core.yaml_file import read_yaml

__all__ = ['LAWS', 'NODE_NAME', 'ParamSpec', 'ControllerParams', 'schema', 'validate',
           'defaults', 'load_params_file', 'flatten', 'to_ros_yaml']

NODE_NAME = 'auv_dive_controller'
LAWS = ('robust', 'paper', 'pid', 'backstepping')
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
    default: Any
    type: type
    description: str
    min: float = -_INF
    max: float = _INF
    unit: str = ''
    min_exclusive: bool = False
    choices: tuple | None = None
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
    values: Mapping[str, Any]

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def as_dict(self) -> dict[str, Any]:
        """Return a plain (flat, dotted) copy including ``law``."""
        out: dict[str, Any] = {'law': self.law}
        out.update({k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in self.values.items()})
        return out


def _f(name: str, default: float, desc: str, unit: str = '', lo: float = -_INF,
       hi: float = _INF, excl: bool = False) -> ParamSpec:
    return ParamSpec(name, float(default), float, desc, lo, hi, unit, excl)


def _pos(name: str, default: float, desc: str, unit: str = '') -> ParamSpec:
    return _f(name, default, desc, unit, 0.0, _INF, True)


def _nonneg(name: str, default: float, desc: str, unit: str = '') -> ParamSpec:
    return _f(name, default, desc, unit, 0.0, _INF, False)


_LAW = ParamSpec('law', 'robust', str, 'control law', choices=LAWS, read_only=True)
_U0 = _pos('u0', 1.54, 'constant forward speed the law assumes', 'm/s')

# Shared backstepping kinematics (paper, robust, backstepping).
_BS_COMMON = (
    _U0,
    _pos('k1', 2.0, 'depth error gain k1 (3.4)', '1/s'),
    _pos('k2', 3.0, 'pitch error gain k2 (3.9)', '1/s'),
    _pos('k3', 2.0, 'pitch-rate error gain k3 (3.15)', 'N m s/rad'),
    ParamSpec('derivatives', 'nominal', str,
              "theta_d', q_d': 'nominal' = analytic with measured z' and z'' = -u0 q; "
              "'filter' = second-order command filters", choices=('nominal', 'filter')),
    _pos('filter.omega_theta', 10.0, 'command filter natural frequency for theta_d', 'rad/s'),
    _pos('filter.omega_q', 20.0, 'command filter natural frequency for q_d', 'rad/s'),
    _pos('filter.zeta', 1.0, 'command filter damping ratio'),
    ParamSpec('compensated', False, bool,
              'use compensated tracking errors (command-filtered backstepping)'),
    _f('theta_max', 1.5707963267948966, 'pitch limit on theta_d', 'rad', 0.0,
       math.pi / 2, True),
    _pos('q_max', 10.0, 'pitch-rate limit on q_d (robust: keeps u0 e_z from demanding '
         'more rate than the fins can make)', 'rad/s'),
    _pos('tau_max', 1000.0, "assumed fin authority abs(Muu_ds) u0^2 ds_max; output clip",
         'N m'),
    _nonneg('accel_tau', 0.1,
            "time constant of the first-order filter on the backward-differenced nu "
            "giving eta'' (0 = raw one-step-delayed difference)", 's'),
)

_ADAPTIVE = (
    _pos('sigma1', 1.0, 'tanh width sigma1 of the L2 term', 'm'),
    _pos('sigma2', 1.0, 'tanh width sigma2 of the L4 term', 'rad^2/s^3'),
    _pos('sigma3', 1.0, 'tanh width sigma3 of the L5 term', 'rad/s'),
    ParamSpec('adapt.gamma', [0.02] * 5, list, 'adaptation gains gamma1..gamma5 (> 0)',
              0.0, _INF, '', True, length=5),
    ParamSpec('adapt.alpha', [0.005] * 5, list, 'leakage alpha1..alpha5 (>= 0)',
              0.0, _INF, '', length=5),
    ParamSpec('adapt.L0', [0.0] * 5, list,
              'leakage targets and initial estimates L10..L50', 0.0, _INF, '', length=5),
    ParamSpec('adapt.leakage_sign', -1, int,
              "-1 = corrected law (minus leakage); +1 = the paper's printed '+alpha' "
              "(diverges like exp(alpha gamma t); for demonstration only)",
              choices=(-1, 1)),
    _pos('w.gamma', 0.02, 'NN adaptation gain Gamma1 = w.gamma * I'),
    _pos('w.leak', 0.005, 'NN leakage Gamma2 = w.leak * I'),
    _f('w.init', 0.0, 'every entry of W0 (initial estimate and leakage target)'),
    ParamSpec('gain_term', 'L4', str,
              "'L4' = paper's -L4 q_d' tanh(e_q q_d'/sigma2); 'rho' = inverse-gain "
              "estimate +rho_hat q_d'", choices=('L4', 'rho')),
    _pos('rho.init', 8.33, 'rho0: rough b^-1 = Iyy - Mq_dot (initial estimate, leakage target)',
         'kg m^2'),
    _nonneg('rho.gamma', 0.5, 'rho_hat adaptation gain', '1/(kg m^2)'),
    _nonneg('rho.alpha', 0.05, 'rho_hat leakage'),
    _pos('rho.min', 1.0, 'projection lower bound of rho_hat', 'kg m^2'),
    _pos('rho.max', 50.0, 'projection upper bound of rho_hat', 'kg m^2'),
    ParamSpec('saturation_adaptation', 'none', str,
              "'none' = adapt always; 'freeze' = stop adaptation while |tau| exceeds "
              "tau_max; 'compensate' = adapt on errors compensated for the torque deficit",
              choices=('none', 'freeze', 'compensate')),
    ParamSpec('projection', False, bool, 'keep L_hat in [0, adapt.L_max] and '
              '||W_hat - W0|| <= w.max_norm'),
    _pos('adapt.L_max', 100.0, 'projection bound of every L_hat'),
    _pos('w.max_norm', 100.0, 'projection bound of ||W_hat - W0||'),
    ParamSpec('z_filter.enabled', False, bool,
              "complementary depth filter: the law uses z_f, z_f' = z' + "
              "z_filter.omega (z - z_f) (measured depth rate z'), instead of the raw "
              "measured depth (false = the paper)"),
    _pos('z_filter.omega', 0.5,
         'crossover of the complementary depth filter: depth-sensor noise above it is '
         "attenuated, the measured depth rate z' is trusted there", 'rad/s'),
    _nonneg('bias.gamma', 0.0,
            "adaptive heave-bias estimate d_hat in theta_d = [... + d_hat]/u0 (integral "
            "action on W - B, fin lift, dfz): d_hat' = bias.gamma [e_z - bias.alpha "
            "(d_hat - bias.init)]; 0 = off (the paper)", '1/s^2'),
    _nonneg('bias.alpha', 0.01, 'leakage of d_hat towards bias.init', 'm'),
    _f('bias.init', 0.0, 'initial estimate and leakage target of d_hat', 'm/s'),
    _pos('bias.max', 0.5, 'projection bound abs(d_hat) <= bias.max (anti-windup)', 'm/s'),
)

_NOMINAL_MODEL = (
    _pos('model.rho', 8.33, 'nominal Iyy - Mq_dot', 'kg m^2'),
    _f('model.m_qq', -188.0, 'nominal Mqq', 'kg m^2'),
    _f('model.m_uq', -2.0, 'nominal Muq', 'kg m'),
    _f('model.m_uw', 24.0, 'nominal Muw', 'kg'),
    _f('model.m_ww', 3.18, 'nominal Mww', 'kg'),
    _f('model.zg_w', 5.8604, 'nominal zg W (metacentric restoring moment)', 'N m'),
)

_PID = (
    _U0,
    ParamSpec('feedforward', True, bool, "add theta_ff = -z_d'/u0 to the pitch command"),
    _nonneg('kp_z', 1.0, 'depth P gain', 'rad/m'),
    _nonneg('ki_z', 0.05, 'depth I gain', 'rad/(m s)'),
    _nonneg('kd_z', 1.0, 'depth D gain (on measured depth-rate error)', 'rad s/m'),
    _f('theta_max', 0.6, 'pitch command limit', 'rad', 0.0, math.pi / 2, True),
    _nonneg('kp_theta', 40.0, 'pitch P gain', 'N m/rad'),
    _nonneg('ki_theta', 5.0, 'pitch I gain', 'N m/(rad s)'),
    _nonneg('kd_theta', 25.0, 'pitch-rate damping gain', 'N m s/rad'),
    _pos('tau_max', 3.5, 'assumed fin authority; output clip', 'N m'),
    _nonneg('int_z_max', 0.3, 'clamp of the depth integrator contribution', 'rad'),
    _nonneg('int_theta_max', 3.0, 'clamp of the pitch integrator contribution', 'N m'),
    ParamSpec('z_filter.enabled', False, bool,
              "complementary depth filter: the PID uses z_f, z_f' = z' + "
              "z_filter.omega (z - z_f) (measured depth rate z'), instead of the raw "
              "measured depth in e_z (false = unfiltered baseline)"),
    _pos('z_filter.omega', 0.5,
         'crossover of the complementary depth filter: depth-sensor noise above it is '
         "attenuated, the measured depth rate z' is trusted there", 'rad/s'),
)

# Law-specific defaults over the shared specs.
_PAPER_DEFAULTS: dict[str, Any] = {}
_ROBUST_DEFAULTS: dict[str, Any] = {
    'k1': 0.45, 'k2': 1.5, 'k3': 20.0, 'derivatives': 'filter', 'compensated': True,
    'theta_max': 0.6, 'q_max': 0.2, 'tau_max': 3.5, 'sigma1': 0.5, 'sigma3': 1.0,
    'adapt.gamma': [0.05, 0.05, 0.5, 0.02, 0.5], 'adapt.alpha': [0.05] * 5,
    'w.gamma': 0.02, 'w.leak': 0.05, 'gain_term': 'rho',
    'saturation_adaptation': 'freeze', 'projection': True, 'adapt.L_max': 20.0,
    'w.max_norm': 50.0, 'z_filter.enabled': True, 'bias.gamma': 0.05,
}
_BACKSTEPPING_DEFAULTS: dict[str, Any] = {
    'k1': 0.6, 'k2': 1.5, 'k3': 20.0, 'derivatives': 'filter', 'compensated': True,
    'theta_max': 0.6, 'q_max': 0.2, 'tau_max': 3.5,
}


def _with_defaults(specs: tuple[ParamSpec, ...], new: dict[str, Any]) -> tuple:
    names = {s.name for s in specs}
    unknown = set(new) - names
    if unknown:
        raise KeyError(sorted(unknown))
    return tuple(replace(s, default=new[s.name]) if s.name in new else s for s in specs)


_SCHEMAS: dict[str, tuple[ParamSpec, ...]] = {
    'paper': _with_defaults((replace(_LAW, default='paper'),) + _BS_COMMON + _ADAPTIVE,
                            _PAPER_DEFAULTS),
    'robust': _with_defaults((_LAW,) + _BS_COMMON + _ADAPTIVE, _ROBUST_DEFAULTS),
    'pid': (replace(_LAW, default='pid'),) + _PID,
    'backstepping': _with_defaults(
        (replace(_LAW, default='backstepping'),) + _BS_COMMON + _NOMINAL_MODEL,
        _BACKSTEPPING_DEFAULTS),
}


def schema(law: str) -> tuple[ParamSpec, ...]:
    """Return the parameter specs of ``law`` (first entry: ``law`` itself)."""
    if law not in _SCHEMAS:
        msg = f"law must be one of {LAWS}, got {law!r}"
        raise ParameterError(msg)
    return _SCHEMAS[law]


def defaults(law: str) -> dict[str, Any]:
    """Return the shipped defaults of ``law`` as a flat dict (lists copied)."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default)
            for s in schema(law)}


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


def _coerce(spec: ParamSpec, value: Any, strict: bool) -> Any:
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
        naming the offending parameter and its allowed range.

    """
    flat = flatten(params)
    law = flat.get('law', 'robust')
    specs = schema(law) if isinstance(law, str) else schema(repr(law))
    by_name = {s.name: s for s in specs}
    for key in flat:
        if key not in by_name:
            msg = f"unknown parameter {key!r} for law {law!r} (known: {sorted(by_name)})"
            raise ParameterError(msg)
    values: dict[str, Any] = {}
    for spec in specs[1:]:
        raw = flat.get(spec.name, spec.default)
        values[spec.name] = _coerce(spec, raw, strict_types and spec.name in flat)
    _cross_checks(law, values)
    return ControllerParams(law, MappingProxyType(values))


def _cross_checks(law: str, v: dict[str, Any]) -> None:
    if law in ('paper', 'robust'):
        for i, g in enumerate(v['adapt.gamma']):
            if g <= 0.0:
                msg = f'adapt.gamma[{i}] must be > 0, allowed (0, inf), got {g}'
                raise ParameterError(msg)
        if v['rho.min'] >= v['rho.max']:
            msg = f"rho.min must be < rho.max, got {v['rho.min']} >= {v['rho.max']}"
            raise ParameterError(msg)
        if abs(v['bias.init']) > v['bias.max']:
            msg = (f"bias.init must lie in [-bias.max, bias.max] = [{-v['bias.max']}, "
                   f"{v['bias.max']}] m/s, got {v['bias.init']}")
            raise ParameterError(msg)
        if not v['rho.min'] <= v['rho.init'] <= v['rho.max']:
            msg = (f"rho.init must lie in [rho.min, rho.max] = [{v['rho.min']}, "
                   f"{v['rho.max']}], got {v['rho.init']}")
            raise ParameterError(msg)


def load_params_file(path: str | Path, node_name: str = NODE_NAME) -> dict[str, Any]:
    """
    Read a ROS 2 params YAML and return the node's parameters as a flat dict.

    Entries under ``/**`` apply first, then ``node_name`` (or ``/node_name``) overrides
    them, as ``--params-file`` does. Types are checked strictly (an integer for a double
    parameter is an error, as in ROS) when the result is passed to
    ``validate(..., strict_types=True)``.

    Raises
    ------
    ParameterError
        unreadable file, invalid YAML, or no section for the node.

    """
    path = Path(path)
    data = read_yaml(path, 'controller params file', ParameterError)
    if not isinstance(data, dict):
        msg = f'{path}: expected a mapping of node names, got {type(data).__name__}'
        raise ParameterError(msg)
    out: dict[str, Any] = {}
    found = False
    for key in ('/**', node_name, '/' + node_name.lstrip('/')):
        section = data.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(
                section.get('ros__parameters'), dict):
            msg = f'{path}: section {key!r} must contain a ros__parameters mapping'
            raise ParameterError(msg)
        found = True
        out.update(flatten(section['ros__parameters']))
    if not found:
        msg = f"{path}: no '{node_name}' or '/**' section with ros__parameters"
        raise ParameterError(msg)
    return out


def _yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_yaml_value(float(x)) for x in v) + ']'
    if isinstance(v, str):
        return v
    return str(v)


def to_ros_yaml(params: ControllerParams, node_name: str = NODE_NAME,
                header: str = '') -> str:
    """Render validated parameters as a ROS 2 params file (nested groups, doubles as 2.0)."""
    lines = [f'# {h}' for h in header.splitlines()]
    lines += [f'{node_name}:', '  ros__parameters:', f'    law: {params.law}']
    groups: dict[str, list[tuple[str, Any]]] = {}
    for name, value in params.values.items():
        if '.' in name:
            g, leaf = name.split('.', 1)
            groups.setdefault(g, []).append((leaf, value))
        else:
            lines.append(f'    {name}: {_yaml_value(value)}')
    for g, items in groups.items():
        lines.append(f'    {g}:')
        lines += [f'      {leaf}: {_yaml_value(v)}' for leaf, v in items]
    return '\n'.join(lines) + '\n'
