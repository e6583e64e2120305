"""
Controller parameters: the schema of every law, validation and ROS 2 params files.

The schemas are declared by the laws themselves (``auv_dive_control.laws``: each law's
:class:`~auv_dive_control.laws.spec.LawSpec` lists its :class:`ParamSpec` with defaults)
and found by the law registry; this module keeps the long-standing names
(``schema``, ``validate``, ``defaults``, ``flatten``, ``ParamSpec``, ``ControllerParams``,
``LAWS``) and holds the ROS params-file I/O (:func:`load_params_file`, :func:`to_ros_yaml`).
Nested YAML groups become dotted names (``filter.omega_theta``), as they do for ROS
parameters. :func:`validate` turns a plain dict (flat dotted keys or nested dicts;
missing keys take the law's defaults) into a read-only :class:`ControllerParams`, raising
:class:`ParameterError` that names the parameter and its allowed range.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.registry import defaults, law_names, schema, validate
from auv_dive_control.laws.spec import ControllerParams, ParamSpec, flatten
from auv_dive_core.yaml_file import read_yaml

# LAWS is served by __getattr__ below (always the registry's current names).
__all__ = ['LAWS', 'NODE_NAME', 'ParamSpec', 'ControllerParams', 'ParameterError',  # noqa: F822
           'schema', 'validate', 'defaults', 'load_params_file', 'flatten', 'to_ros_yaml',
           'law_names']

NODE_NAME = 'auv_dive_controller'


def __getattr__(name: str) -> tuple[str, ...]:
    """``LAWS``: the registered law names, read from the registry when asked for."""
    if name == 'LAWS':
        return law_names()
    msg = f'module {__name__!r} has no attribute {name!r}'
    raise AttributeError(msg)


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
