"""
Declare ROS parameters from a schema (descriptors, on-set validator); check params files.

A schema is a sequence of specs with the attributes of
``auv_dive_control.params.ParamSpec`` (``name, default, type, description, min, max,
unit, min_exclusive, choices, length, read_only``); :class:`NodeParam` is the same shape
for node-level parameters. The validator callback is registered *before* declaring, so
values from ``--params-file`` are checked too (ROS calls it once per parameter while
declaring; cross-parameter checks run after every parameter is declared).

Params files (``--params-file``), checked by the node itself because rcl does not:

* before rclpy starts (:meth:`CommandLine.check_files`): a missing, unreadable or
  malformed file is one line naming the file (rcl raises an ``RCLError`` traceback);
* while declaring (:class:`ParameterSet`): every value in every file that applies to the
  node is checked against the schema, type included, so a bad value is refused naming
  the file. rcl merges the files and silently *drops* a later value whose type differs
  from an earlier one for the same key (``k: 0.5`` then ``k: abc`` runs on 0.5), and an
  int written for a double (``2`` for ``2.0``) is refused with "write 2.0";
* a section keyed by the plain node name (``auv_dive_controller:``) applies only to a
  node in the root namespace; under ``__ns:=/auv1`` ROS ignores it silently and the node
  runs on defaults. If a file has such a section and nothing else of the file applies,
  the node refuses to start and says to key it ``/**:`` (or ``/**/name:``).

Precedence (rcl): the files in order, then ``-p``; for the same parameter the later
argument wins, whether ``--params-file`` or ``-p``.
"""
from __future__ import annotations

import contextlib
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import yaml
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ['NodeParam', 'descriptor', 'check_value', 'ParameterSet', 'undeclared_overrides',
           'ParamsFileError', 'CommandLine', 'ParamsSection', 'read_params_file',
           'key_matches', 'command_line', 'check_file_value', 'write_params_file',
           'params_yaml', 'yaml_value', 'yaml_key']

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
        if _ACTIVE:
            # The node's own params files, checked before ROS applies them (see above).
            _ACTIVE[-1].check_node(node.get_fully_qualified_name(), specs)
        node.add_on_set_parameters_callback(self._on_set)
        for spec in specs:
            default = list(spec.default) if spec.type in (list, tuple) else spec.default
            node.declare_parameter(spec.name, default, descriptor(spec))
        self._declaring = False
        self.values = {n: _plain(_get(node, n)) for n in self._specs}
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


def _get(node: Node, name: str) -> Any:
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException as exc:
        # An empty list ([]) from -p or a file has no type in ROS: the value is unset.
        msg = (f"parameter {name} has no value (an empty list [] has no type in ROS; "
               "write [''] for an empty string list)")
        raise ValueError(msg) from exc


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


# --- params files -----------------------------------------------------------------------

class ParamsFileError(ValueError):
    """A params file that cannot be used: missing, malformed, a bad value, or ignored."""


@dataclass(frozen=True)
class ParamsSection:
    """One node section of a params file: its key and its flattened parameters."""

    path: str
    key: str                        # as written: '/**', 'auv_dive_controller', '/ns/name'
    values: Mapping[str, Any]       # dotted name -> value (nested mappings flattened)


def _flatten(prefix: str, tree: Mapping[Any, Any], out: dict[str, Any]) -> None:
    for k, v in tree.items():
        name = f'{prefix}{k}'
        if isinstance(v, Mapping):
            _flatten(name + '.', v, out)
        else:
            out[name] = v


def read_params_file(path: str | Path) -> tuple[ParamsSection, ...]:
    """
    Read a ROS 2 params file into its node sections; ParamsFileError (one line) if bad.

    The layout rcl accepts: a mapping of node keys, each holding exactly one
    ``ros__parameters`` mapping (nested mappings are dotted names); an empty file has no
    sections.
    """
    text_path = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        msg = f'params file {text_path}: cannot read it ({exc.strerror or exc})'
        raise ParamsFileError(msg) from exc
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or type(exc).__name__
        msg = f'params file {text_path}: not valid YAML{where}: {problem}'
        raise ParamsFileError(msg) from exc
    if tree is None:
        return ()
    if not isinstance(tree, Mapping):
        msg = (f'params file {text_path}: must be a mapping of node names '
               f'(e.g. "/**:" then "ros__parameters:"), got a {type(tree).__name__}')
        raise ParamsFileError(msg)
    sections = []
    for key, body in tree.items():
        if (not isinstance(body, Mapping) or set(body) != {'ros__parameters'}
                or not isinstance(body['ros__parameters'], (Mapping, type(None)))):
            msg = (f'params file {text_path}: section {key!r} must hold exactly one '
                   "'ros__parameters:' mapping")
            raise ParamsFileError(msg)
        values: dict[str, Any] = {}
        _flatten('', body['ros__parameters'] or {}, values)
        sections.append(ParamsSection(text_path, str(key), values))
    return tuple(sections)


def _key_regex(key: str) -> re.Pattern[str]:
    pattern = key if key.startswith('/') else '/' + key
    parts = []
    for token in pattern.split('/')[1:]:
        if token == '**':
            parts.append('(?:/[^/]+)*')
        elif token == '*':
            parts.append('/[^/]+')
        else:
            parts.append('/' + re.escape(token))
    return re.compile(''.join(parts))


def key_matches(key: str, fqn: str) -> bool:
    """
    Return True when a params-file node key applies to the node ``fqn`` ('/auv1/name').

    rcl's rules: a key without a leading slash is rooted (``name`` = ``/name``), ``*``
    is one name token, ``**`` any number of tokens (``/**`` = every node).
    """
    return _key_regex(key).fullmatch(fqn) is not None


def _yaml_type(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, list):
        return 'array'
    return type(value).__name__


_FLOAT_TEXT = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?')


def check_file_value(spec: Any, value: Any) -> str | None:
    """
    Return the error text if a params-file value does not fit ``spec``, else None.

    The type is checked as ROS types the YAML value, then range and choices.
    """
    kind = spec.type
    got = _yaml_type(value)
    if (kind is float and got == 'string' and _FLOAT_TEXT.fullmatch(value.strip())
            and any(c in value for c in '.eE')):
        got, value = 'double', float(value)    # '1e-05': YAML 1.1 text, a double for rcl
    if kind is float:
        if got == 'integer':
            return f'{spec.name} is a double: write {value}.0, not {value}'
        if got != 'double':
            return f'{spec.name} must be a double, got {got} {value!r}'
    elif kind is int:
        if got != 'integer':
            return f'{spec.name} must be an integer, got {got} {value!r}'
    elif kind is bool:
        if got != 'bool':
            return f'{spec.name} must be true or false, got {got} {value!r}'
    elif kind is str:
        if got != 'string':
            return f'{spec.name} must be a string, got {got} {value!r}'
    elif kind is list:
        if got != 'array' or not all(_yaml_type(v) == 'double' for v in value):
            ints = got == 'array' and all(_yaml_type(v) in ('double', 'integer') for v in value)
            hint = ' (write every element with a decimal point, e.g. 0.0)' if ints else ''
            return f'{spec.name} must be a list of doubles{hint}, got {value!r}'
    elif kind is tuple:
        if got != 'array' or not all(_yaml_type(v) == 'string' for v in value):
            return f'{spec.name} must be a list of strings, got {value!r}'
    return check_value(spec, value)


@dataclass
class CommandLine:
    """The ROS arguments of a node process that matter for its parameters."""

    params_files: list[str] = field(default_factory=list)
    namespace: str | None = None        # from -r __ns:=
    node_name: str | None = None        # from -r __node:= (or -r name:__node:=)
    _cache: dict[str, tuple[ParamsSection, ...]] = field(default_factory=dict, repr=False)

    @classmethod
    def parse(cls, argv: Sequence[str]) -> CommandLine:
        """Read ``--params-file``, ``-r __ns:=`` and ``-r __node:=`` from ``--ros-args``."""
        out = cls()
        in_ros = False
        args = list(argv)
        i = 0
        while i < len(args):
            arg = args[i]
            if arg == '--ros-args':
                in_ros = True
            elif arg == '--' and in_ros:
                in_ros = False
            elif in_ros and arg == '--params-file':
                if i + 1 >= len(args):
                    msg = '--params-file needs a file name'
                    raise ParamsFileError(msg)
                out.params_files.append(args[i + 1])
                i += 1
            elif in_ros and arg in ('-r', '--remap') and i + 1 < len(args):
                rule = args[i + 1]
                target, _, value = rule.partition(':=')
                target = target.rpartition(':')[2]
                if target == '__ns':
                    out.namespace = value
                elif target == '__node':
                    out.node_name = value
                i += 1
            i += 1
        return out

    def sections(self, path: str) -> tuple[ParamsSection, ...]:
        """Return the sections of one of the files (read once)."""
        if path not in self._cache:
            self._cache[path] = read_params_file(path)
        return self._cache[path]

    def check_files(self) -> None:
        """Read every params file now (ParamsFileError naming the first bad one)."""
        for path in self.params_files:
            self.sections(path)

    def check_node(self, fqn: str, specs: Sequence[Any]) -> None:
        """
        Check every value of ``specs`` in every file section that applies to ``fqn``.

        Raises ParamsFileError for a bad value, and for a file that names this node
        only in a section the namespace makes ROS ignore.
        """
        name = fqn.rpartition('/')[2]
        by_name = {s.name: s for s in specs}
        for path in self.params_files:
            sections = self.sections(path)
            applies = [s for s in sections if key_matches(s.key, fqn)]
            ignored = [s for s in sections if not key_matches(s.key, fqn)
                       and s.key.strip('/').rpartition('/')[2] == name]
            if ignored and not applies:
                msg = (f'params file {path}: section {ignored[0].key!r} does not apply to '
                       f'{fqn} (a plain node name is matched only in the root namespace, '
                       "and ROS would silently ignore it); key it '/**:' or "
                       f"'/**/{name}:'")
                raise ParamsFileError(msg)
            for section in applies:
                for pname, value in section.values.items():
                    spec = by_name.get(pname)
                    if spec is None:
                        continue
                    err = check_file_value(spec, value)
                    if err:
                        msg = f'params file {path} [{section.key}]: {err}'
                        raise ParamsFileError(msg)


_ACTIVE: list[CommandLine] = []


@contextlib.contextmanager
def command_line(cmdline: CommandLine) -> Iterator[CommandLine]:
    """Make ``cmdline`` the one ParameterSet checks files against while building a node."""
    _ACTIVE.append(cmdline)
    try:
        yield cmdline
    finally:
        _ACTIVE.remove(cmdline)


# --- writing params files ---------------------------------------------------------------

def yaml_value(v: Any) -> str:
    """One parameter value as ROS 2 YAML (doubles always with a decimal point: 2.0)."""
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        if math.isnan(v):
            return '.nan'
        if math.isinf(v):
            return '.inf' if v > 0 else '-.inf'
        text = repr(v)
        if 'e' in text and '.' not in text.split('e')[0]:
            mant, exp = text.split('e')
            text = f'{mant}.0e{exp if exp[0] in "+-" else "+" + exp}'
        return text
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(yaml_value(x) for x in v) + ']'
    return str(v)


def params_yaml(key: str, params: Mapping[str, Any], header: str = '') -> str:
    """Render one ``key: ros__parameters:`` section (dotted names kept flat)."""
    lines = [f'# {h}' if h else '#' for h in header.splitlines()]
    lines += [f'{yaml_key(key)}:', '  ros__parameters:']
    lines += [f'    {k}: {yaml_value(v)}' for k, v in params.items()]
    if not params:
        lines[-1] = '  ros__parameters: {}'
    return '\n'.join(lines) + '\n'


def yaml_key(key: str) -> str:
    """Quote a node key for YAML: ``/**`` needs it (``*`` starts an alias)."""
    return f"'{key}'" if '*' in key else key


def write_params_file(path: str | Path, node: str, params: Mapping[str, Any],
                      header: str = '') -> Path:
    """
    Write a ROS 2 params file with one section keyed ``node`` and return its path.

    ``node`` is a node name (``auv_dive_controller``: root namespace only) or a pattern
    such as ``/**`` (applies to the node under any namespace; what the bring-up writes).
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(params_yaml(node, params, header))
    return out
