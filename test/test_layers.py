"""The layer rules of doc/design.md (and TEAM.md), read from the sources with ast.

* a module imports only from its own layer or below (0 core, 1 control, 2 sim, 3 ROS edge
  incl. the two node.py, 4 tools); within the tools, bag and campaign never import the
  bring-up (the orchestrator sits above them);
* no import cycles, between modules or between packages (node.py counted apart);
* the cores (layers 0-2) import neither rclpy nor a ROS message package;
* imports at module top: a lazy import (inside a function or class) only of an optional
  heavy dependency (matplotlib, dask, distributed, pyarrow, pandas; the optional MCAP
  codecs zstandard, lz4; ament_index_python, present only on a ROS install), with a
  comment why on its line or the line above; never of an auv_dive package;
* test-only helpers live under test/: no package module imports pytest or a test helper.

One test per module, so a failure names the module (and so its owner).
"""
from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = {'auv_dive_core': 0, 'auv_dive_control': 1, 'auv_dive_sim': 2, 'auv_dive_ros': 3,
          'auv_dive_bag': 4, 'auv_dive_campaign': 4, 'auv_dive_bringup': 4}
ROS_EDGE_MODULES = {'auv_dive_control.node', 'auv_dive_sim.node'}
ORCHESTRATOR = 'auv_dive_bringup'
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
                'nav_msgs', 'sensor_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'lifecycle_msgs',
                'rosidl_runtime_py', 'launch', 'launch_ros', 'unique_identifier_msgs',
                'action_msgs', 'composition_interfaces'}
OPTIONAL_HEAVY = {'matplotlib', 'dask', 'distributed', 'pyarrow', 'pandas', 'zstandard', 'lz4',
                  'ament_index_python'}   # the last: only on a ROS install
TEST_ONLY = {'pytest', 'ros_probe', 'ros_domain', 'fake_launch', 'conftest', '_pytest'}


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix('')
    parts = list(rel.parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


MODULE_FILES = {_module_name(p): p for pkg in LAYERS for p in sorted((REPO / pkg).rglob('*.py'))}


def layer(module: str) -> int:
    """Layer of an auv_dive module."""
    if module in ROS_EDGE_MODULES:
        return 3
    return LAYERS[module.split('.')[0]]


def unit(module: str) -> str:
    """The package-level unit of a module (node.py counted apart from its package)."""
    return module if module in ROS_EDGE_MODULES else module.split('.')[0]


class Import:
    """One import statement: target module, line, lazy (not at module level), comment."""

    def __init__(self, target: str, line: int, lazy: bool, commented: bool) -> None:
        self.target = target
        self.line = line
        self.lazy = lazy
        self.commented = commented

    @property
    def top(self) -> str:
        return self.target.split('.')[0]


def _resolve_relative(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    base = module.split('.') if is_package else module.split('.')[:-1]
    if node.level > 1:
        base = base[:-(node.level - 1)]
    return '.'.join(base + ([node.module] if node.module else []))


@functools.lru_cache(maxsize=None)
def imports_of(module: str) -> tuple[Import, ...]:
    """Every import of a module, with the names an ``from x import y`` may mean (x.y)."""
    path = MODULE_FILES[module]
    source = path.read_text()
    lines = source.splitlines()
    tree = ast.parse(source, str(path))
    out: list[Import] = []

    def commented(lineno: int) -> bool:
        here = lines[lineno - 1]
        above = lines[lineno - 2].strip() if lineno >= 2 else ''
        return '#' in here or above.startswith('#')

    def visit(node: ast.AST, lazy: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = lazy or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                               ast.ClassDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    out.append(Import(alias.name, child.lineno, lazy, commented(child.lineno)))
            elif isinstance(child, ast.ImportFrom):
                target = (_resolve_relative(module, child, path.name == '__init__.py')
                          if child.level else child.module or '')
                # 'from pkg import mod' imports pkg.mod: count the modules it names,
                # else the package or module it names
                subs = [f'{target}.{a.name}' for a in child.names
                        if f'{target}.{a.name}' in MODULE_FILES]
                for name in subs or [target]:
                    out.append(Import(name, child.lineno, lazy, commented(child.lineno)))
            visit(child, inner)
    visit(tree, False)
    return tuple(out)


def _internal(imp: Import) -> str | None:
    """The auv_dive module an import refers to (longest known prefix), if any."""
    if imp.top not in LAYERS:
        return None
    parts = imp.target.split('.')
    while parts:
        name = '.'.join(parts)
        if name in MODULE_FILES:
            return name
        parts.pop()
    return imp.top


def violations(module: str) -> list[str]:
    """Every layer-rule violation of one module, one line each."""
    out = []
    where = f'{MODULE_FILES[module].relative_to(REPO)}'
    core = layer(module) <= 2
    for imp in imports_of(module):
        target = _internal(imp)
        at = f'{where}:{imp.line}'
        if target is not None and target != module:
            if layer(target) > layer(module):
                out.append(f'{at}: layer {layer(module)} imports {target} (layer '
                           f'{layer(target)})')
            if (unit(target) == ORCHESTRATOR and unit(module) != ORCHESTRATOR
                    and layer(module) == 4):
                out.append(f'{at}: {unit(module)} imports the orchestrator {target} '
                           '(bring-up sits above the bag and campaign tools)')
            if imp.lazy and unit(target) != unit(module):
                out.append(f'{at}: lazy import of {target} (cross-package imports at module '
                           'top)')
            elif imp.lazy:
                out.append(f'{at}: lazy import of {target} (imports at module top)')
        elif target is None:
            if core and imp.top in ROS_PACKAGES:
                out.append(f'{at}: a core module (layer {layer(module)}) imports {imp.target}')
            if imp.top in TEST_ONLY:
                out.append(f'{at}: imports the test-only {imp.target} (helpers live in test/)')
            if imp.lazy and not imp.target.startswith('__future__'):
                if imp.top not in OPTIONAL_HEAVY:
                    out.append(f'{at}: lazy import of {imp.target} (only an optional heavy '
                               f'dependency {sorted(OPTIONAL_HEAVY)} may be lazy)')
                elif not imp.commented:
                    out.append(f'{at}: lazy import of {imp.target} without a comment why')
    return out


def _graph(key) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for module in MODULE_FILES:
        for imp in imports_of(module):
            target = _internal(imp)
            if target is not None and key(target) != key(module):
                graph.setdefault(key(module), set()).add(key(target))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(set(graph) | {w for ws in graph.values() for w in ws}):
        if v not in index:
            strong(v)
    return out


@pytest.mark.parametrize('module', sorted(MODULE_FILES))
def test_module_follows_the_layer_rules(module: str) -> None:
    problems = violations(module)
    assert not problems, '\n'.join(problems)


def test_no_import_cycles_between_packages() -> None:
    found = cycles(_graph(unit))
    assert not found, f'package import cycles: {found}'


def test_no_import_cycles_between_modules() -> None:
    found = cycles(_graph(lambda m: m))
    assert not found, f'module import cycles: {found}'


def test_the_checker_sees_what_it_must(tmp_path: Path, monkeypatch) -> None:
    """A planted violation of each rule is reported (the checker can fail)."""
    pkg = tmp_path / 'auv_dive_core'
    pkg.mkdir()
    (pkg / '__init__.py').write_text('')
    (pkg / 'bad.py').write_text(
        'import rclpy\nfrom auv_dive_ros import contract\nimport pytest\n\n\n'
        'def f():\n    import json\n    from auv_dive_sim import plant\n'
        '    import matplotlib\n    # pyarrow is optional and heavy\n    import pyarrow\n')
    monkeypatch.setattr(sys.modules[__name__], 'REPO', tmp_path)
    monkeypatch.setitem(MODULE_FILES, 'auv_dive_core.bad', pkg / 'bad.py')
    imports_of.cache_clear()
    try:
        text = '\n'.join(violations('auv_dive_core.bad'))
    finally:
        imports_of.cache_clear()
    assert 'a core module (layer 0) imports rclpy' in text
    assert 'layer 0 imports auv_dive_ros' in text
    assert 'test-only pytest' in text
    assert 'lazy import of json' in text
    assert 'lazy import of auv_dive_sim' in text and 'cross-package' in text
    assert 'lazy import of matplotlib without a comment why' in text
    assert 'lazy import of pyarrow' not in text
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
