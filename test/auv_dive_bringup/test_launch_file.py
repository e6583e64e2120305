"""launch/dive.launch.py cannot run here (no `launch` package): check it compiles and names
the three nodes with the executables setup.py installs."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_launch_file_compiles_and_names_the_nodes() -> None:
    path = REPO / 'launch' / 'dive.launch.py'
    source = path.read_text()
    tree = ast.parse(source, str(path))
    compile(tree, str(path), 'exec')
    funcs = [n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]
    assert 'generate_launch_description' in funcs
    nodes = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', '') == 'Node':
            kw = {k.arg: k.value.value for k in call.keywords
                  if isinstance(k.value, ast.Constant)}
            nodes[kw['name']] = kw['executable']
    assert nodes == {'auv_dive_simulator': 'simulator', 'auv_dive_controller': 'controller',
                     'auv_dive_recorder': 'recorder'}
    setup = (REPO / 'setup.py').read_text()
    for exe, target in (('simulator', 'auv_dive_sim.node:main'),
                        ('controller', 'auv_dive_control.node:main'),
                        ('recorder', 'auv_dive_bag.recorder:main')):
        assert f"'{exe} = {target}'" in setup
