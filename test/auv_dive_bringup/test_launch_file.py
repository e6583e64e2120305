"""launch/dive.launch.py consumes the bring-up plan: same processes, params, waits and limits
as the dive command. The launch packages are not in the venv, so the launch file is built
against recording stand-ins (fake_launch.py) and its event handlers are called with fake
process-exit events."""
from __future__ import annotations

import ast
import importlib
import re
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
import yaml

from auv_dive_bringup import dive, entry_points
from auv_dive_bringup import plan as bringup_plan
from auv_dive_ros import contract
from fake_launch import (LAUNCH_FILE, Context, DeclareLaunchArgument, EmitEvent, ExitEvent,
                         LogInfo, Node, OpaqueFunction, RegisterEventHandler, Shutdown,
                         TimerAction, load_launch_file)

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def launch_module(monkeypatch: pytest.MonkeyPatch) -> Any:
    return load_launch_file(monkeypatch)


def _defaults(**changes: str) -> dict[str, str]:
    values = {a.name: a.default for a in bringup_plan.ARGUMENTS}
    values.update(changes)
    return values


def _launch(launch_module: Any, **changes: str) -> tuple[list[Any], list[Any]]:
    """(declared arguments, actions of the plan) for launch arguments ``changes``."""
    desc = launch_module.generate_launch_description()
    declared = [e for e in desc.entities if isinstance(e, DeclareLaunchArgument)]
    [opaque] = [e for e in desc.entities if isinstance(e, OpaqueFunction)]
    return declared, opaque.run(Context(_defaults(**changes)))


def _nodes(actions: list[Any]) -> list[Node]:
    return [a for a in actions if isinstance(a, Node)]


def _as_ros_args(node: Node) -> list[str]:
    """The --ros-args launch_ros builds for a Node (name, namespace, parameters)."""
    kw = node.kwargs
    args = ['-r', f'__node:={kw["name"]}']
    if kw.get('namespace'):
        args += ['-r', f'__ns:={kw["namespace"]}']
    for f in kw['parameters']:
        args += ['--params-file', f]
    return args


def _files(paths: list[str], root: Path) -> list[str]:
    """Contents of params files with the run directory replaced by a marker."""
    return [Path(p).read_text().replace(str(root), '<out>') for p in paths]


def test_launch_file_declares_the_plan_arguments(launch_module: Any) -> None:
    desc = launch_module.generate_launch_description()
    declared = {e.name: e.kwargs for e in desc.entities if isinstance(e, DeclareLaunchArgument)}
    assert list(declared) == [a.name for a in bringup_plan.ARGUMENTS]
    for arg in bringup_plan.ARGUMENTS:
        assert declared[arg.name]['default_value'] == arg.default
        assert declared[arg.name].get('choices') == (list(arg.choices) if arg.choices else None)
    assert declared['law']['choices'] == list(bringup_plan.law_names())
    assert set(bringup_plan.law_names()) >= {'robust', 'paper', 'pid', 'backstepping'}
    assert declared['record']['choices'] == ['true', 'false']


def test_launch_and_dive_start_the_same_plan(launch_module: Any, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    _, actions = _launch(launch_module, out=str(tmp_path / 'launch'), duration='60',
                         law='pid', lockstep='false')
    launched = _nodes(actions)
    # The dive command with the same options, its processes captured instead of started.
    started: list[tuple[str, list[str]]] = []

    class Child:
        """The simulator ends the run at once; the others run until stopped."""

        def __init__(self, module: str) -> None:
            self.proc = self
            self.code = 0 if module == 'auv_dive_sim.node' else None

        def poll(self) -> int | None:
            return self.code

        def stop(self, timeout: float, interrupted: bool = False) -> int:
            self.code = 0
            return 0

    def fake_start(name, module, ros_args, env=None, log_path=None, extra_args=None):
        assert module == dive.ENTRY_MODULE
        started.append((entry_points.MODULES[extra_args[0]], list(ros_args)))
        return Child(started[-1][0])

    monkeypatch.setattr(dive, 'start_node', fake_start)
    options = dive.options_from_cli(['--out', str(tmp_path / 'dive'), '--duration', '60',
                                     '--law', 'pid', '--realtime'])
    plan = bringup_plan.plan_run(options)
    result, _ = dive.run_plan(plan)
    assert result.ok, result.failure
    assert [m for m, _ in started] == [p.module for p in plan.processes]
    assert [n.kwargs['executable'] for n in launched] == [p.executable for p in plan.processes]
    assert [n.kwargs['package'] for n in launched] == ['auv_dive'] * len(plan.processes)
    for node, (_, dive_args), proc in zip(launched, started, plan.processes):
        launch_args = _as_ros_args(node)
        # Same node name, namespace and params-file order; the files' contents are equal
        # but for the run directory.
        assert [a for a in launch_args if not a.endswith('.yaml')] == \
            [a for a in dive_args if not a.endswith('.yaml')]
        assert _files([a for a in launch_args if a.endswith('.yaml')], tmp_path / 'launch') == \
            _files([a for a in dive_args if a.endswith('.yaml')], tmp_path / 'dive')
        assert dive_args == proc.ros_args()
        assert node.kwargs['sigterm_timeout'] == str(plan.stop_timeout)
    sim = yaml.safe_load(Path(plan.process('simulator').params_files[0]).read_text())
    values = sim['/**']['ros__parameters']
    assert values['duration'] == 60.0 and isinstance(values['duration'], float)
    assert values['lockstep'] is False


def test_every_node_has_an_installed_executable() -> None:
    tree = ast.parse((REPO / 'setup.py').read_text())
    scripts = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str) and ' = ' in n.value]
    entries = dict(s.split(' = ') for s in scripts)
    for spec in contract.NODES:
        assert entries.get(spec.executable) == \
            f'auv_dive_bringup.entry_points:{spec.executable}', spec
        assert entry_points.ENTRIES[spec.executable] == (spec.module, spec.function)
        module = importlib.import_module(spec.module)
        assert callable(getattr(module, spec.function)), spec
    assert set(entry_points.ENTRIES) == {n.executable for n in contract.NODES}


def test_bad_launch_arguments_are_one_clear_error(launch_module: Any, tmp_path: Path) -> None:
    with pytest.raises(bringup_plan.PlanError, match=r"law must be one of .*got 'foo'"):
        _launch(launch_module, law='foo', out=str(tmp_path / 'a'))
    with pytest.raises(bringup_plan.PlanError, match=r"duration must be a number >= 0, got 'x'"):
        _launch(launch_module, duration='x', out=str(tmp_path / 'b'))
    with pytest.raises(bringup_plan.PlanError, match=r"record must be true or false"):
        _launch(launch_module, record='maybe', out=str(tmp_path / 'c'))
    with pytest.raises(bringup_plan.PlanError, match='not a valid ROS namespace'):
        _launch(launch_module, namespace='/9bad', out=str(tmp_path / 'd'))
    with pytest.raises(bringup_plan.PlanError, match='real_time_factor must be a number > 0'):
        _launch(launch_module, real_time_factor='0', out=str(tmp_path / 'e'))


def test_record_false_has_no_recorder_and_no_wait_for_it(launch_module: Any,
                                                         tmp_path: Path) -> None:
    _, actions = _launch(launch_module, record='false', out=str(tmp_path / 'run'))
    nodes = _nodes(actions)
    assert [n.kwargs['executable'] for n in nodes] == ['controller', 'simulator']
    waits = {}
    for n in nodes:
        for f in n.kwargs['parameters']:
            values = yaml.safe_load(Path(f).read_text())['/**']['ros__parameters']
            if 'wait_for_subscribers' in values:
                waits[n.kwargs['executable']] = values['wait_for_subscribers']
    # Each waits only for the other, which starts at once: no start_timeout stall.
    assert waits == {'controller': ['cmd/pitch_torque'], 'simulator': ['odom']}


def test_recorded_run_waits_for_the_recorder(tmp_path: Path) -> None:
    plan = bringup_plan.plan_run(bringup_plan.RunOptions(out=tmp_path / 'run'))

    def values(label: str, i: int = -1) -> dict[str, Any]:
        text = Path(plan.process(label).params_files[i]).read_text()
        return yaml.safe_load(text)['/**']['ros__parameters']

    sim_wait = values('simulator')['wait_for_subscribers']
    ctl_wait = values('controller')['wait_for_subscribers']
    # Every recorded topic each node publishes is waited for (recorder matched), the
    # shared ones with the peer node too.
    assert sorted(sim_wait) == sorted(
        ['odom:2'] + [t.name for t in contract.published_by(contract.SIMULATOR_NODE)
                      if t.recorded and t.name != 'odom'])
    assert sorted(ctl_wait) == sorted(['cmd/pitch_torque:2', 'controller/internals',
                                       '/diagnostics'])
    rec = values('recorder')
    assert rec['output'] == str(tmp_path / 'run' / 'bag')
    assert sorted(rec['topics']) == sorted(f'{n}={t}' for n, t in
                                           contract.recorded_topics(['']).items())
    embedded = dict(e.split('=', 1) for e in rec['extra_files'])
    assert set(embedded) == {'controller_node_params', 'simulator_params'}
    assert rec['controller_params_file'].endswith('controller_law.yaml')
    assert Path(rec['scenario_file']).name == 'scenario_paper.yaml'
    # The shipped recorder settings come along, re-keyed.
    assert values('recorder', 0)['nice'] == 10


def test_namespace_and_two_vehicles(launch_module: Any, tmp_path: Path) -> None:
    _, actions = _launch(launch_module, namespace='auv1', out=str(tmp_path / 'one'))
    assert {n.kwargs['namespace'] for n in _nodes(actions)} == {'/auv1'}
    _, actions = _launch(launch_module, vehicles='auv1, auv2', out=str(tmp_path / 'two'))
    nodes = _nodes(actions)
    assert [(n.kwargs['namespace'], n.kwargs['executable']) for n in nodes] == [
        (None, 'recorder'), ('/auv1', 'controller'), ('/auv1', 'simulator'),
        ('/auv2', 'controller'), ('/auv2', 'simulator')]
    files = {n.kwargs['namespace']: n.kwargs['parameters'] for n in nodes
             if n.kwargs['executable'] == 'simulator'}
    sims = {ns: yaml.safe_load(Path(f[0]).read_text())['/**']['ros__parameters']
            for ns, f in files.items()}
    clock = {ns: v[bringup_plan.PUBLISH_CLOCK_PARAM] for ns, v in sims.items()}
    assert clock == {'/auv1': True, '/auv2': False}        # one shared /clock ...
    # ... and one time: the owner waits for auv2's lockstep states, auv2 for the clock.
    assert sims['/auv1'][bringup_plan.LOCKSTEP_PEERS_PARAM] == ['/auv2']
    assert sims['/auv2']['use_sim_time'] is True and 'use_sim_time' not in sims['/auv1']
    assert bringup_plan.LOCKSTEP_PEERS_PARAM not in sims['/auv2']
    # auv2 starts once its controller, the recorder and the owner read its odom.
    assert 'odom:3' in sims['/auv2']['wait_for_subscribers']
    assert 'odom:2' in sims['/auv1']['wait_for_subscribers']
    rec = [n for n in nodes if n.kwargs['executable'] == 'recorder'][0]
    topics = yaml.safe_load(Path(rec.kwargs['parameters'][1]).read_text())[
        '/**']['ros__parameters']['topics']
    names = [t.split('=')[0] for t in topics]
    assert '/auv1/odom' in names and '/auv2/odom' in names and names.count('/clock') == 1


def test_default_run_directories_are_distinct(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    now = datetime(2024, 5, 1, 12, 30, 15)
    first = bringup_plan.claim_run_dir(None, now)
    second = bringup_plan.claim_run_dir(None, now)
    assert first.name == 'auv_dive_20240501_123015'
    assert second.name == 'auv_dive_20240501_123015_2'
    assert re.fullmatch(r'auv_dive_\d{8}_\d{6}', bringup_plan.claim_run_dir(None).name)
    (first / 'bag').mkdir()
    with pytest.raises(bringup_plan.PlanError, match='bag exists'):
        bringup_plan.claim_run_dir(first)


def _handlers(actions: list[Any]) -> dict[str, Any]:
    """label -> on_exit handler, in the order of the nodes."""
    nodes = _nodes(actions)
    regs = [a for a in actions if isinstance(a, RegisterEventHandler)]
    out = {}
    for reg in regs:
        handler = reg.args[0]
        node = handler.kwargs['target_action']
        label = f"{(node.kwargs['namespace'] or '').strip('/')}/{node.kwargs['executable']}"
        out[label.lstrip('/')] = handler.kwargs['on_exit']
    assert len(out) == len(nodes)
    return out


def test_the_launch_ends_with_the_run_and_fails_when_a_node_dies(launch_module: Any,
                                                                 tmp_path: Path) -> None:
    _, actions = _launch(launch_module, vehicles='auv1,auv2', out=str(tmp_path / 'run'),
                         duration='20')
    handlers = _handlers(actions)
    timers = [a for a in actions if isinstance(a, TimerAction)]
    assert len(timers) == 1 and timers[0].kwargs['period'] > 20   # the run's time limit
    with pytest.raises(launch_module.RunFailed, match='did not end within'):
        timers[0].kwargs['actions'][0].kwargs['function'](Context({}))
    ctx = Context({})
    # A node dying fails the launch (the exception makes ros2 launch exit 1).
    with pytest.raises(launch_module.RunFailed, match=r'auv1/controller exited with code -9'):
        handlers['auv1/controller'](ExitEvent(-9), ctx)
    with pytest.raises(launch_module.RunFailed, match='exited before the end of the run'):
        handlers['recorder'](ExitEvent(0), ctx)
    # The run ends when both simulators have finished: then a drain, then shutdown.
    assert handlers['auv1/simulator'](ExitEvent(0), ctx) is None
    end = handlers['auv2/simulator'](ExitEvent(0), ctx)
    assert isinstance(end[0], LogInfo) and isinstance(end[1], TimerAction)
    [emit] = end[1].kwargs['actions']
    assert isinstance(emit, EmitEvent) and isinstance(emit.kwargs['event'], Shutdown)
    assert end[1].kwargs['period'] == 0.5
    # Stopped nodes exiting 0 during the shutdown are fine; a failed stop is not.
    ctx.is_shutdown = True
    assert handlers['recorder'](ExitEvent(0), ctx) is None
    assert handlers['auv2/controller'](ExitEvent(0), ctx) is None
    with pytest.raises(launch_module.RunFailed, match='code -15'):
        handlers['auv1/controller'](ExitEvent(-15), ctx)
    # Killed by the terminal's SIGINT before its interpreter ran any code: not a failure.
    [note] = handlers['auv2/simulator'](ExitEvent(-2), ctx)
    assert isinstance(note, LogInfo) and 'while starting' in note.kwargs['msg']
    ctx.is_shutdown = False
    with pytest.raises(launch_module.RunFailed, match='code -2'):
        handlers['auv2/simulator'](ExitEvent(-2), ctx)


def test_until_stopped_has_no_time_limit(launch_module: Any, tmp_path: Path) -> None:
    _, actions = _launch(launch_module, duration='0', out=str(tmp_path / 'run'))
    assert not [a for a in actions if isinstance(a, TimerAction)]
    plan_files = [f for n in _nodes(actions) if n.kwargs['executable'] == 'simulator'
                  for f in n.kwargs['parameters']]
    values = yaml.safe_load(Path(plan_files[0]).read_text())['/**']['ros__parameters']
    assert values['duration'] == 0.0 and values['exit_at_end'] is False


def test_launch_file_imports_only_the_plan_and_launch() -> None:
    tree = ast.parse(LAUNCH_FILE.read_text())
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert {m for m in mods if m and m.startswith('auv_dive')} == {'auv_dive_bringup'}
    assert not [n for n in ast.walk(tree) if isinstance(n, ast.Constant)
                and n.value in ('robust', 'odom:2', 'auv_dive_controller')]


def test_package_declares_the_launch_dependencies() -> None:
    import xml.etree.ElementTree as ET
    root = ET.parse(REPO / 'package.xml').getroot()
    deps = {e.text for e in root.iter('exec_depend')}
    assert {'launch', 'launch_ros', 'ros2launch'} <= deps
