"""
Parameters of the controller runtime: one schema for the node, replay and headless runs.

:data:`RUNTIME_PARAMS` lists every runtime parameter (flat dotted names, as ROS
parameters) with default, type, range, unit and whether it applies live; the controller
node declares them from here (``auv_dive_ros.parameters`` reads the same attributes as
``auv_dive_control.params.ParamSpec``). :class:`RuntimeConfig` is the validated value set.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.spec import ParamSpec
from auv_dive_control.reference import REFERENCE_MODES, StageConfig
from auv_dive_control.supervisor import SupervisorConfig

__all__ = ['RuntimeParam', 'RUNTIME_PARAMS', 'RuntimeConfig', 'ESTIMATE_POLICIES',
           'GOVERNOR_LIMITS']

_INF = math.inf
ESTIMATE_POLICIES = ('reset', 'keep')
GOVERNOR_LIMITS = ('law', 'param')


# a runtime parameter is described exactly like a law parameter (one definition)
RuntimeParam = ParamSpec


def _sup(name: str, desc: str, lo: float, hi: float, unit: str, excl: bool = False,
         kind: type = float) -> RuntimeParam:
    default = getattr(SupervisorConfig(), name)
    return RuntimeParam(f'supervisor.{name}', kind(default), kind, desc, lo, hi, unit, excl)


#: ROS names of the reference-stage parameters -> StageConfig fields
_STAGE_NAMES = {'envelope.enabled': 'envelope', 'envelope.z_min': 'z_min',
                'envelope.z_max': 'z_max', 'envelope.margin': 'margin',
                'governor.enabled': 'governor', 'governor.omega': 'omega',
                'governor.rate_fraction': 'rate_fraction',
                'governor.accel_fraction': 'accel_fraction',
                'governor.theta_max': 'theta_max', 'governor.q_max': 'q_max',
                'governor.bumpless': 'bumpless', 'governor.speed_tau': 'speed_tau',
                'governor.u_min': 'u_min'}


def _stage(name: str, desc: str, lo: float = -_INF, hi: float = _INF, unit: str = '',
           excl: bool = False) -> RuntimeParam:
    default = getattr(StageConfig(), _STAGE_NAMES[name])
    kind = type(default)
    if kind is bool:
        return RuntimeParam(name, default, bool, desc)
    return RuntimeParam(name, float(default), float, desc, lo, hi, unit, excl)


RUNTIME_PARAMS: tuple[RuntimeParam, ...] = (
    RuntimeParam('rate_hz', 50.0, float, 'control rate (free-running timer; lockstep: nominal '
                 'period for the first step and the dt bounds)', 0.0, 1000.0, 'Hz', True),
    RuntimeParam('lockstep', False, bool, 'step once per received state (the simulator in '
                 'lockstep) instead of on a timer', read_only=True),
    RuntimeParam('state_timeout', 0.5, float, 'no accepted state for this long (steady clock) '
                 '-> safe state', 0.0, 3600.0, 's', True),
    RuntimeParam('use_achieved_torque', False, bool, 'pass the achieved torque (sim/truth tau) '
                 'to saturation-aware adaptation (simulation only)'),
    RuntimeParam('reference.mode', 'sinusoid', str, "'sinusoid' = the paper's z_d = mean + "
                 "amplitude sin(omega t) (4.2); 'topic' = reference/depth through the "
                 'prefilter (switching to it restarts the prefilter at the current depth)',
                 choices=REFERENCE_MODES),
    RuntimeParam('reference.mean', 10.0, float, 'sinusoid mean depth', -1e4, 1e4, 'm'),
    RuntimeParam('reference.amplitude', 3.0, float, 'sinusoid amplitude', 0.0, 1e4, 'm'),
    RuntimeParam('reference.omega', 0.2, float, 'sinusoid angular frequency', 0.0, 100.0,
                 'rad/s'),
    RuntimeParam('reference.prefilter_omega', 0.1, float, 'bandwidth of the third-order '
                 'set-point prefilter (topic mode)', 0.0, 100.0, 'rad/s', True),
    RuntimeParam('estimates_on_restart', 'reset', str, 'on a new episode (source restart or '
                 "switch): 'reset' the law (estimates and filters) or 'keep' its estimates",
                 choices=ESTIMATE_POLICIES),
    RuntimeParam('estimates_on_activate', 'keep', str, "lifecycle activation: 'keep' the "
                 "estimates (filters track while inactive) or 'reset' the law",
                 choices=ESTIMATE_POLICIES),
    RuntimeParam('health.warn_hold', 2.0, float, 'an event-like warning (flood, second '
                 'publisher, restart, ...) stays this long after its last occurrence',
                 0.0, 3600.0, 's'),
    RuntimeParam('health.flood_ratio', 4.0, float, 'states arriving faster than this times '
                 'rate_hz are a flood (reported; coalesced in free-running)', 1.0, 1e6, '',
                 True),
    _stage('envelope.enabled', 'depth envelope: the reference is kept envelope.margin inside '
           '[envelope.z_min, envelope.z_max] and the laws\' pitch barrier keeps the vehicle '
           'there'),
    _stage('envelope.z_min', 'minimum depth of the envelope (the default keeps the vehicle '
           'below the surface)', -1e4, 1e5, 'm'),
    _stage('envelope.z_max', 'maximum depth of the envelope', -1e4, 1e5, 'm'),
    _stage('envelope.margin', 'the reference is kept this far inside the envelope', 0.0, 1e4,
           'm'),
    _stage('governor.enabled', 'reference governor: shape the reference to what the vehicle '
           'can fly (depth rate <= governor.rate_fraction u sin(governor.theta_max), '
           'acceleration <= governor.accel_fraction u governor.q_max, u the measured speed); '
           'a feasible reference passes unchanged'),
    _stage('governor.omega', 'bandwidth of the (critically damped) governor', 0.0, 100.0,
           'rad/s', True),
    _stage('governor.rate_fraction', 'fraction of u sin(theta_max) allowed as depth rate',
           0.0, 1.0, '', True),
    _stage('governor.accel_fraction', 'fraction of u q_max allowed as depth acceleration',
           0.0, 10.0, '', True),
    RuntimeParam('governor.limits', 'law', str, "'law' = the governor assumes the law's "
                 "theta_max and q_max (governor.theta_max / governor.q_max for a law without "
                 "one); 'param' = always governor.theta_max and governor.q_max",
                 choices=GOVERNOR_LIMITS),
    _stage('governor.theta_max', 'pitch limit the governor assumes (see governor.limits)',
           0.0, math.pi / 2, 'rad', True),
    _stage('governor.q_max', 'pitch-rate limit the governor assumes (see governor.limits)',
           0.0, 100.0, 'rad/s', True),
    _stage('governor.bumpless', 'the governor starts at the measured depth and depth rate '
           '(else on the reference)'),
    _stage('governor.speed_tau', 'time constant of the governor\'s surge-speed low-pass',
           0.0, 1e3, 's'),
    _stage('governor.u_min', 'floor of the surge speed the governor uses', 0.0, 1e2, 'm/s',
           True),
    _sup('depth_min', 'lowest plausible depth (NED z, + down)', -1e4, 1e5, 'm'),
    _sup('depth_max', 'deepest plausible depth', -1e4, 1e5, 'm'),
    _sup('position_max', 'bound on |x|, |y|', 0.0, 1e12, 'm', True),
    _sup('speed_max', 'bound on |u|, |v|, |w|, |z_dot|', 0.0, 1e3, 'm/s', True),
    _sup('rate_max', 'bound on |p|, |q|, |r|', 0.0, 1e3, 'rad/s', True),
    _sup('roll_max', 'bound on |roll|', 0.0, math.pi, 'rad', True),
    _sup('pitch_max', 'bound on |pitch|', 0.0, math.pi / 2, 'rad', True),
    _sup('jump_depth', 'depth step allowed between states beyond speed_max * dt', 0.0, 1e5,
         'm'),
    _sup('jump_angle', 'roll/pitch step allowed beyond rate_max * dt', 0.0, math.pi, 'rad'),
    _sup('confirm_states', 'consecutive consistent states that confirm a jump', 1, 1000, '',
         kind=int),
    _sup('restart_threshold', 'stamps going back by more than this = source restart (new '
         'episode)', 0.0, 1e6, 's', True),
    _sup('future_tolerance', 'a stamp this far ahead of the clock is rejected', 0.0, 1e6, 's'),
    _sup('stamp_jump_max', 'a stamp this far ahead of the last accepted needs confirmation',
         0.0, 1e9, 's', True),
    _sup('source_timeout', 'another publisher takes over after the current one was silent '
         'this long', 0.0, 3600.0, 's'),
)
_SPECS = {p.name: p for p in RUNTIME_PARAMS}


@dataclass(frozen=True)
class RuntimeConfig:
    """Validated runtime parameters (see :data:`RUNTIME_PARAMS` for units and ranges)."""

    rate_hz: float = 50.0
    lockstep: bool = False
    state_timeout: float = 0.5
    use_achieved_torque: bool = False
    reference_mode: str = 'sinusoid'
    reference_mean: float = 10.0
    reference_amplitude: float = 3.0
    reference_omega: float = 0.2
    prefilter_omega: float = 0.1
    estimates_on_restart: str = 'reset'
    estimates_on_activate: str = 'keep'
    warn_hold: float = 2.0
    flood_ratio: float = 4.0
    governor_limits: str = 'law'
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    stage: StageConfig = field(default_factory=StageConfig)

    def __post_init__(self) -> None:
        for name, value in self.values().items():
            err = check(_SPECS[name], value)
            if err:
                raise ParameterError(err)

    @property
    def period(self) -> float:
        """Nominal control period 1 / rate_hz, s."""
        return 1.0 / self.rate_hz

    def values(self) -> dict[str, Any]:
        """Return the flat parameter dict (ROS names)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name in ('supervisor', 'stage'):
                continue
            out[_ROS_NAME.get(f.name, f.name)] = getattr(self, f.name)
        for f in fields(self.supervisor):
            out[f'supervisor.{f.name}'] = getattr(self.supervisor, f.name)
        for name, attr in _STAGE_NAMES.items():
            out[name] = getattr(self.stage, attr)
        return out

    @classmethod
    def from_values(cls, values: Mapping[str, Any],
                    base: RuntimeConfig | None = None) -> RuntimeConfig:
        """Build from flat ROS names over ``base`` (defaults); other names are ignored.

        Raises
        ------
        ParameterError
            a value of the wrong type or out of range (named).

        """
        base = base or cls()
        mine: dict[str, Any] = {}
        sup: dict[str, Any] = {}
        stage: dict[str, Any] = {}
        for name, value in values.items():
            spec = _SPECS.get(name)
            if spec is None:
                continue
            value = _coerce(spec, value)
            if name.startswith('supervisor.'):
                sup[name.split('.', 1)[1]] = value
            elif name in _STAGE_NAMES:
                stage[_STAGE_NAMES[name]] = value
            else:
                mine[_FIELD.get(name, name)] = value
        return replace(base, supervisor=base.supervisor.replace(**sup),
                       stage=replace(base.stage, **stage) if stage else base.stage, **mine)


_ROS_NAME = {'reference_mode': 'reference.mode', 'reference_mean': 'reference.mean',
             'reference_amplitude': 'reference.amplitude',
             'reference_omega': 'reference.omega',
             'prefilter_omega': 'reference.prefilter_omega',
             'warn_hold': 'health.warn_hold', 'flood_ratio': 'health.flood_ratio',
             'governor_limits': 'governor.limits'}
_FIELD = {v: k for k, v in _ROS_NAME.items()}


def _coerce(spec: RuntimeParam, value: Any) -> Any:
    if spec.type is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if spec.type is int and isinstance(value, float) and value.is_integer():
        value = int(value)
    if not isinstance(value, spec.type) or (spec.type is not bool and isinstance(value, bool)):
        msg = f'{spec.name} must be of type {spec.type.__name__}, got {value!r}'
        raise ParameterError(msg)
    err = check(spec, value)
    if err:
        raise ParameterError(err)
    return value


def check(spec: RuntimeParam, value: Any) -> str:
    """Return why ``value`` breaks ``spec`` ('' if it does not)."""
    if spec.choices is not None:
        return '' if value in spec.choices else (
            f'{spec.name} must be one of {spec.choices}, got {value!r}')
    if spec.type in (float, int):
        v = float(value)
        low_bad = v <= spec.min if spec.min_exclusive else v < spec.min
        if not math.isfinite(v) or low_bad or v > spec.max:
            lo = '(' if spec.min_exclusive else '['
            unit = f' {spec.unit}' if spec.unit else ''
            return f'{spec.name} must be in {lo}{spec.min:g}, {spec.max:g}]{unit}, got {value}'
    return ''
