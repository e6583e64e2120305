"""
Declare ROS parameters from a schema, with descriptors and an on-set validator.

A schema is a sequence of specs with the attributes of
``auv_dive_control.params.ParamSpec`` (``name, default, type, description, min, max,
unit, min_exclusive, choices, length, read_only``); :class:`NodeParam` is the same shape
for node-level parameters. The validator callback is registered *before* declaring, so
values from ``--params-file`` are checked too (ROS calls it once per parameter while
declaring; cross-parameter checks run after every parameter is declared).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ['NodeParam', 'descriptor', 'check_value', 'ParameterSet', 'undeclared_overrides']

_BIG = sys.float_info.max


@dataclass(frozen=True)
class NodeParam:
    """
    A node-level parameter (same attributes as auv_dive_control.params.ParamSpec).

    ``type`` is float, int, bool, str, list (of floats) or tuple (list of strings).
    """

    name: str
    default: Any
    type: type
    description: str
    min: float = -math.inf
    max: float = math.inf
    unit: str = ''
    min_exclusive: bool = False
    choices: tuple | None = None
    length: int | None = None
    read_only: bool = False


_ROS_TYPE = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
             bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING,
             list: ParameterType.PARAMETER_DOUBLE_ARRAY,
             tuple: ParameterType.PARAMETER_STRING_ARRAY}


def _range_text(spec: Any) -> str:
    if spec.choices is not None:
        return f'one of {tuple(spec.choices)}'
    if spec.type in (bool, str, tuple):
        return ''
    lo = '(' if spec.min_exclusive else '['
    hi = ']' if math.isfinite(spec.max) else ')'
    return f'{lo}{spec.min:g}, {spec.max:g}{hi}'


def descriptor(spec: Any) -> ParameterDescriptor:
    """Build the ParameterDescriptor of a spec: type, description with unit, range."""
    text = spec.description
    if spec.unit:
        text += f' [{spec.unit}]'
    rng = _range_text(spec)
    if rng:
        text += f', allowed {rng}'
    desc = ParameterDescriptor(name=spec.name, type=_ROS_TYPE[spec.type], description=text,
                               read_only=bool(spec.read_only))
    if spec.choices is not None:
        desc.additional_constraints = f'one of {tuple(spec.choices)}'
    lo = spec.min if math.isfinite(spec.min) else -_BIG
    hi = spec.max if math.isfinite(spec.max) else _BIG
    if spec.type is float and (math.isfinite(spec.min) or math.isfinite(spec.max)):
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                        step=0.0)]
    elif spec.type is int and spec.choices is None and (
            math.isfinite(spec.min) or math.isfinite(spec.max)):
        desc.integer_range = [IntegerRange(from_value=int(max(lo, -2**63)),
                                           to_value=int(min(hi, 2**63 - 1)), step=1)]
    return desc


def check_value(spec: Any, value: Any) -> str | None:
    """Return an error message naming the parameter if ``value`` breaks ``spec``, else None."""
    name = spec.name
    if spec.type is float or spec.type is list:
        items = list(value) if spec.type is list else [value]
        if spec.type is list and spec.length is not None and len(items) != spec.length:
            return f'{name} must have length {spec.length}, got {len(items)}'
        for i, v in enumerate(items):
            label = f'{name}[{i}]' if spec.type is list else name
            if not math.isfinite(v):
                return f'{label} must be finite, allowed {_range_text(spec)}, got {v}'
            low_bad = v <= spec.min if spec.min_exclusive else v < spec.min
            if low_bad or v > spec.max:
                unit = f' {spec.unit}' if spec.unit else ''
                return f'{label} must be in {_range_text(spec)}{unit}, got {v}'
    elif spec.type is int and spec.choices is None:
        if value < spec.min or value > spec.max:
            return f'{name} must be in {_range_text(spec)}, got {value}'
    if spec.choices is not None and value not in spec.choices:
        return f'{name} must be {_range_text(spec)}, got {value!r}'
    return None


class ParameterSet:
    """
    The declared parameters of one node, validated on every set.

    ``node`` has nothing declared yet for these names; ``specs`` is the schema;
    ``check_all`` an optional cross-parameter check of the full merged value dict
    (returns an error message or None; runs on every live update and once after
    declaring); ``on_change`` is called with the merged dict before an accepted live
    update is committed (raising ValueError refuses it).
    """

    def __init__(self, node: Node, specs: Sequence[Any],
                 check_all: Callable[[dict[str, Any]], str | None] | None = None,
                 on_change: Callable[[dict[str, Any]], None] | None = None) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._check_all = check_all
        self._on_change = on_change
        self._declaring = True
        self.values: dict[str, Any] = {}
        node.add_on_set_parameters_callback(self._on_set)
        for spec in specs:
            default = list(spec.default) if spec.type in (list, tuple) else spec.default
            node.declare_parameter(spec.name, default, descriptor(spec))
        self._declaring = False
        self.values = {n: _plain(node.get_parameter(n).value) for n in self._specs}
        if self._check_all is not None:
            err = self._check_all(dict(self.values))
            if err:
                raise ValueError(err)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        merged = dict(self.values)
        ours = [p for p in params if p.name in self._specs]
        if not ours:
            return SetParametersResult(successful=True)   # use_sim_time, another schema
        for p in ours:
            spec = self._specs[p.name]
            value = _plain(p.value)
            err = check_value(spec, value)
            if err:
                return SetParametersResult(successful=False, reason=err)
            merged[p.name] = value
        if not self._declaring and self._check_all is not None:
            err = self._check_all(dict(merged))
            if err:
                return SetParametersResult(successful=False, reason=err)
        if not self._declaring:
            if self._on_change is not None:
                try:
                    self._on_change(dict(merged))   # must change nothing when it raises
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            self.values = merged
        return SetParametersResult(successful=True)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def as_dict(self) -> Mapping[str, Any]:
        """Return a copy of the current values."""
        return dict(self.values)


def _plain(value: Any) -> Any:
    """ROS array values -> Python lists."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return list(value)
    return value


def undeclared_overrides(node: Node) -> list[str]:
    """Names given to the node (params file, -p) that it never declared: likely typos."""
    overrides = getattr(node, '_parameter_overrides', {})
    return sorted(n for n in overrides
                  if not node.has_parameter(n) and not n.startswith('qos_overrides.'))
