"""
The one bring-up plan: what a dive run starts, with which parameters, waits and limits.

Both ``python -m auv_dive_bringup.dive`` (the ``dive`` command) and
``ros2 launch auv_dive dive.launch.py`` build a :class:`Plan` with :func:`plan_run` from
the same :class:`RunOptions` (the launch file from its arguments, :data:`ARGUMENTS`)
and start exactly its processes, so the two cannot drift apart:

* processes, in start order: the recorder (if recording), then per vehicle the
  controller and the simulator; each with its node name, namespace and params files;
* params files, all written into ``<out>/params`` with ``/**`` keys, so they apply to
  the node under any namespace: the shipped files (``config/recorder.yaml``, the law's
  ``config/controller_<law>.yaml``) are re-keyed, the rest comes from the scenario;
* waits (the ``wait_for_subscribers`` of each node, derived from the contract): the
  controller starts only once the recorder and the simulator match its publishers, the
  simulator publishes its first state only once the recorder matches every recorded
  topic it publishes and the controller is on ``odom``; so the bag holds the run from
  t = 0. Without the recorder nobody waits for it (no start-up stall);
* recorder inputs: the files the bag embeds (law params, controller node params,
  simulator params, scenario), and the fully qualified topics it records;
* timeouts: the start waits, the wall-time limit of the run, the drain time between the
  end of the run and stopping the others, and each process's SIGINT grace.

The run ends when every simulator has exited 0 (``exit_at_end``); any node exiting
otherwise fails it. Several vehicles (``vehicles=('auv1', 'auv2')``) get a namespace
each, their own controller/simulator params and one shared clock (only the first
simulator publishes ``/clock``); one recorder records them all.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from auv_dive_control import laws as control_laws
from auv_dive_control.errors import ParameterError
from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import resolve_config
from auv_dive_ros import contract
from auv_dive_ros.parameters import ParamsFileError, key_matches, params_yaml, read_params_file
from auv_dive_ros.run_params import controller_node_parameters, sim_parameters
from auv_dive_sim.scenario import ScenarioConfig, load_scenario

__all__ = ['PlanError', 'Argument', 'ARGUMENTS', 'RunOptions', 'NodeRun', 'Plan',
           'law_names', 'options_from_arguments', 'make_plan', 'plan_run', 'claim_run_dir',
           'environment', 'PARAMS_KEY', 'PUBLISH_CLOCK_PARAM']

#: key of every params file the plan writes: applies under any namespace
PARAMS_KEY = '/**'
#: simulator parameter that turns its /clock off (simnode; only the first vehicle's is on)
PUBLISH_CLOCK_PARAM = 'publish_clock'
#: simulator parameter listing the lockstep vehicles the clock's owner waits for (simnode)
LOCKSTEP_PEERS_PARAM = 'lockstep_peers'
_NS_TOKEN = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


class PlanError(ValueError):
    """Options that do not make a run (unknown law, bad number, unknown file); says why."""


def law_names() -> tuple[str, ...]:
    """Return the names of the registered laws (the registry of ``auv_dive_control.laws``)."""
    return tuple(control_laws.law_names())


# --- arguments (dive CLI and launch file) -------------------------------------------------

@dataclass(frozen=True)
class Argument:
    """One run argument: ``name:=value`` in the launch file, ``--name`` in ``dive``."""

    name: str
    default: str
    description: str
    choices: tuple[str, ...] | None = None


def _arguments() -> tuple[Argument, ...]:
    return (
        Argument('law', 'robust', 'control law (config/controller_<law>.yaml)', law_names()),
        Argument('lockstep', 'true', 'deterministic lockstep, faster than real time (true) '
                 'or free-running at real_time_factor (false)', ('true', 'false')),
        Argument('duration', '', 'simulated time, s (empty: the scenario, 600.0; 0: until '
                 'stopped)'),
        Argument('real_time_factor', '1.0', 'free-running pace, simulated s per wall s'),
        Argument('record', 'true', 'record the run with the auv_dive recorder',
                 ('true', 'false')),
        Argument('out', '', 'run directory to create (params/, bag/); empty: '
                 'auv_dive_<YYYYmmdd_HHMMSS> in the working directory'),
        Argument('scenario', 'scenario_paper.yaml', 'scenario file (a name in config/ or a '
                 'path)'),
        Argument('controller_params', '', 'law params file (empty: '
                 'config/controller_<law>.yaml)'),
        Argument('namespace', '', 'namespace of the vehicle (e.g. /auv1); empty: none'),
        Argument('vehicles', '', 'several vehicles in one graph: comma-separated '
                 'namespaces (auv1,auv2), one shared /clock, one bag'),
    )


ARGUMENTS: tuple[Argument, ...] = _arguments()


@dataclass(frozen=True)
class RunOptions:
    """What a run is asked to be (validated by :func:`make_plan`)."""

    out: Path | None = None                 # None: a new auv_dive_<time> in the cwd
    law: str | None = None                  # None: the law file's, else 'robust'
    lockstep: bool = True
    duration: float | None = None           # None: the scenario's; 0: until stopped
    real_time_factor: float = 1.0
    record: bool = True
    scenario: str = 'scenario_paper.yaml'
    controller_params: str | None = None
    namespace: str = ''
    vehicles: tuple[str, ...] = ()
    # per-vehicle parameters over the plan's, by node: e.g. {'auv2': {'controller':
    # {'reference.mean': 12.0}, 'simulator': {'initial_eta': [0.0, 0.0, 12.0, ...]}}}
    vehicle_params: Mapping[str, Mapping[str, Mapping[str, Any]]] = field(
        default_factory=dict)


def _bool(name: str, text: str) -> bool:
    value = text.strip().lower()
    if value in ('true', '1', 'yes', 'on'):
        return True
    if value in ('false', '0', 'no', 'off'):
        return False
    msg = f'{name} must be true or false, got {text!r}'
    raise PlanError(msg)


def _float(name: str, text: str, low: float, allow_low: bool = True) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    ok = math.isfinite(value) and (value >= low if allow_low else value > low)
    if not ok:
        rel = '>=' if allow_low else '>'
        msg = f'{name} must be a number {rel} {low:g}, got {text!r}'
        raise PlanError(msg)
    return value


def options_from_arguments(values: Mapping[str, str]) -> RunOptions:
    """
    Build RunOptions from launch-style string arguments (``law:=pid duration:=60``).

    Every value is checked: ``law`` against :func:`law_names`, numbers as floats
    (``60`` is 60.0 s), booleans as true/false. Unknown names are an error.
    """
    known = {a.name: a for a in ARGUMENTS}
    unknown = sorted(set(values) - set(known))
    if unknown:
        msg = f'unknown argument(s) {unknown}; known: {sorted(known)}'
        raise PlanError(msg)
    v = {name: str(values.get(name, arg.default)) for name, arg in known.items()}
    law = v['law'].strip()
    if law not in law_names():
        msg = f'law must be one of {law_names()}, got {law!r}'
        raise PlanError(msg)
    duration = None if not v['duration'].strip() else _float('duration', v['duration'], 0.0)
    vehicles = tuple(s.strip() for s in v['vehicles'].split(',') if s.strip())
    return RunOptions(
        out=Path(v['out']) if v['out'].strip() else None,
        law=law, lockstep=_bool('lockstep', v['lockstep']), duration=duration,
        real_time_factor=_float('real_time_factor', v['real_time_factor'], 0.0, False),
        record=_bool('record', v['record']), scenario=v['scenario'].strip(),
        controller_params=v['controller_params'].strip() or None,
        namespace=v['namespace'].strip(), vehicles=vehicles)


def _namespace(text: str) -> str:
    """'' or '/a/b' from 'a/b', '/a/b/', ...; PlanError for an invalid ROS namespace."""
    tokens = [t for t in text.strip().strip('/').split('/')] if text.strip('/ ') else []
    for token in tokens:
        if not _NS_TOKEN.fullmatch(token):
            msg = (f'namespace {text!r} is not a valid ROS namespace (tokens of letters, '
                   'digits and _, each starting with a letter)')
            raise PlanError(msg)
    return '/' + '/'.join(tokens) if tokens else ''


# --- the plan ---------------------------------------------------------------------------

@dataclass(frozen=True)
class NodeRun:
    """One process of the plan: a node of the contract with its namespace and files."""

    label: str                          # unique: 'simulator', 'auv1/controller'
    node: str                           # node name (contract)
    namespace: str                      # '' or '/auv1'
    params_files: tuple[Path, ...]      # in order (later wins), all '/**'-keyed
    ends_run: bool = False              # the run is over when every such node exited 0

    @property
    def spec(self) -> contract.NodeSpec:
        """The contract's NodeSpec (executable, module)."""
        return contract.node_spec(self.node)

    @property
    def executable(self) -> str:
        """Console script (``ros2 run auv_dive <executable>``, launch_ros ``Node``)."""
        return self.spec.executable

    @property
    def module(self) -> str:
        """Module of the node's ``main`` (what the entry point imports)."""
        return self.spec.module

    @property
    def fqn(self) -> str:
        """Fully qualified node name."""
        return f'{self.namespace}/{self.node}'

    def ros_args(self) -> list[str]:
        """Return the ``--ros-args`` of the process, as launch_ros builds them for a Node."""
        args = ['-r', f'__node:={self.node}']
        if self.namespace:
            args += ['-r', f'__ns:={self.namespace}']
        for path in self.params_files:
            args += ['--params-file', str(path)]
        return args


@dataclass(frozen=True)
class Plan:
    """A run ready to start (params files written by :func:`plan_run`)."""

    out: Path
    law: str
    lockstep: bool
    duration: float                     # simulated s; 0 = until stopped
    namespaces: tuple[str, ...]         # one per vehicle ('' = root)
    processes: tuple[NodeRun, ...]      # in start order
    files: Mapping[Path, str]           # every params file: path -> YAML text
    bag: Path | None                    # None: not recorded
    recorder_inputs: Mapping[str, Path]  # key -> file the bag embeds
    recorded_topics: Mapping[str, str]  # fully qualified topic -> type
    start_timeout: float                # s: each node's wait for its matches
    run_timeout: float | None           # s wall: the run must end within (None: no end)
    drain_time: float                   # s between the end of the run and the stop
    stop_timeout: float                 # s: SIGINT grace before SIGTERM

    def process(self, label: str) -> NodeRun:
        """Return the process with this label."""
        for p in self.processes:
            if p.label == label:
                return p
        msg = f'no process {label!r} in the plan: {[p.label for p in self.processes]}'
        raise KeyError(msg)

    def write(self) -> None:
        """Write every params file (the directories are created)."""
        for path, text in self.files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)

    def describe(self) -> str:
        """One line for the log."""
        mode = 'lockstep' if self.lockstep else 'real time'
        span = f'{self.duration:g} s simulated' if self.duration > 0 else 'until stopped'
        who = ', '.join(ns or '/' for ns in self.namespaces)
        rec = f'bag {self.bag}' if self.bag is not None else 'not recorded'
        return f'bringup: {self.law}, {span}, {mode}, vehicle(s) {who}; {rec}; out {self.out}'


def claim_run_dir(base: Path | None, now: datetime | None = None) -> Path:
    """
    Create and return the run directory.

    ``base`` given: it is created if missing, and its ``bag`` must not exist yet.
    None: a new ``auv_dive_<YYYYmmdd_HHMMSS>`` in the working directory, with a suffix
    ``_2``, ``_3``... when taken (mkdir is atomic, so two launches never share one).
    """
    if base is not None:
        base.mkdir(parents=True, exist_ok=True)
        if (base / 'bag').exists():
            msg = f'{base / "bag"} exists; choose a new out directory'
            raise PlanError(msg)
        return base
    stamp = (now or datetime.now()).strftime('%Y%m%d_%H%M%S')
    for i in range(1, 1000):
        path = Path(f'auv_dive_{stamp}' + (f'_{i}' if i > 1 else ''))
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path.resolve()
    msg = f'no free run directory auv_dive_{stamp}_* in {Path.cwd()}'
    raise PlanError(msg)


def _section_values(path: Path, node: str) -> dict[str, Any]:
    """
    Return the values a shipped params file gives ``node`` under any namespace.

    Sections merge in file order; one keyed by the plain node name counts too (the plan
    re-keys it).
    """
    values: dict[str, Any] = {}
    found = False
    for section in read_params_file(path):
        last = section.key.strip('/').rpartition('/')[2]
        if key_matches(section.key, f'/{node}') or last == node:
            values.update(section.values)
            found = True
    if not found:
        msg = f'{path}: no section for {node} (or /**)'
        raise PlanError(msg)
    return values


def _publishes_clock(sim_index: int) -> bool:
    return sim_index == 0


def _sim_waits(record: bool, clock: bool, lockstep_peer: bool = False) -> list[str]:
    """
    Return the simulator's wait_for_subscribers.

    The recorder on each recorded topic it publishes, plus the controller on odom (and
    the clock's owner, which reads a lockstep peer's odom); without the recorder only
    the controller (and the owner).
    """
    extra = 1 if lockstep_peer else 0
    if not record:
        return [f'{contract.ODOM}:{1 + extra}' if extra else contract.ODOM]
    waits = []
    for t in contract.published_by(contract.SIMULATOR_NODE):
        if not t.recorded or (t.name == contract.CLOCK and not clock):
            continue
        n = 1 + (1 + extra if t.name == contract.ODOM else 0)
        waits.append(f'{t.name}:{n}' if n > 1 else t.name)
    return waits


def _controller_waits(record: bool) -> list[str]:
    """
    Return the controller's wait_for_subscribers.

    The simulator (and the recorder) on the command, the recorder on every other
    recorded topic it publishes.
    """
    if not record:
        return [contract.CMD_PITCH_TORQUE]
    waits = []
    for t in contract.published_by(contract.CONTROLLER_NODE):
        if not t.recorded:
            continue
        n = (1 if t.name == contract.CMD_PITCH_TORQUE else 0) + 1
        waits.append(f'{t.name}:{n}' if n > 1 else t.name)
    return waits


def make_plan(options: RunOptions, out: Path) -> Plan:
    """
    Build the plan of a run into the run directory ``out`` (nothing is written).

    PlanError for options that cannot run: unknown law or file, a law file for
    another law, a bad namespace, a duplicate vehicle.
    """
    try:
        scenario_file = resolve_config(options.scenario)
        cfg: ScenarioConfig = load_scenario(scenario_file)
        law_file = resolve_config(options.controller_params or
                                  f'controller_{options.law or "robust"}.yaml')
        law_values = _section_values(law_file, contract.CONTROLLER_NODE)
        recorder_values = (_section_values(resolve_config('recorder.yaml'),
                                           contract.RECORDER_NODE)
                           if options.record else {})
    except (ConfigError, ParamsFileError, ParameterError) as exc:
        raise PlanError(str(exc)) from exc
    file_law = str(law_values.get('law', 'robust'))
    law = options.law or file_law
    if law not in law_names():
        msg = f'law must be one of {law_names()}, got {law!r}'
        raise PlanError(msg)
    if law != file_law:
        msg = f'law {law!r} but the controller params file {law_file} is for {file_law!r}'
        raise PlanError(msg)
    law_values['law'] = law
    if options.duration is not None:
        cfg = cfg.replace(duration=float(options.duration)) if options.duration > 0 else cfg
    duration = 0.0 if options.duration == 0 else float(cfg.duration)
    if options.vehicles:
        namespaces = tuple(_namespace(v) for v in options.vehicles)
        if len(set(namespaces)) != len(namespaces) or '' in namespaces:
            msg = f'vehicles must be distinct non-empty namespaces, got {options.vehicles}'
            raise PlanError(msg)
    else:
        namespaces = (_namespace(options.namespace),)
    unknown = sorted(set(options.vehicle_params) - {ns.strip('/') for ns in namespaces})
    if unknown:
        msg = f'vehicle_params for unknown vehicle(s) {unknown}'
        raise PlanError(msg)
    for vehicle, by_node in options.vehicle_params.items():
        bad = sorted(set(by_node) - {'controller', 'simulator'})
        if bad:
            msg = f"vehicle_params[{vehicle!r}]: nodes are 'controller', 'simulator', got {bad}"
            raise PlanError(msg)
    multi = len(namespaces) > 1
    pdir = out / 'params'
    files: dict[Path, str] = {}

    def add(name: str, node: str, values: Mapping[str, Any], why: str) -> Path:
        path = pdir / name
        files[path] = params_yaml(PARAMS_KEY, values, header=(
            f'{node}: {why} (bring-up plan; {PARAMS_KEY} applies under any namespace)'))
        return path

    start_timeout = 30.0
    stop_timeout = 10.0
    processes: list[NodeRun] = []
    inputs: dict[str, Path] = {'scenario_file': scenario_file}
    vehicle_procs: list[NodeRun] = []
    for i, ns in enumerate(namespaces):
        prefix = ns.strip('/').replace('/', '_') + '_' if multi else ''
        label = ns.strip('/') + '/' if multi else ''
        law_path = add(f'{prefix}controller_law.yaml', contract.CONTROLLER_NODE,
                       law_values, f'law parameters from {law_file}')
        node_values = controller_node_parameters(cfg, options.lockstep,
                                                 _controller_waits(options.record))
        node_values['start_timeout'] = start_timeout
        # The simulator takes up to ~3 s to exit after its last state (it waits for the
        # recorder's and the controller's acknowledgements, which come with the DDS
        # heartbeat): the controller must not call that a lost state before the stop.
        node_values['state_timeout'] = max(float(node_values['state_timeout']), 5.0)
        own = options.vehicle_params.get(ns.strip('/'), {})
        node_values.update(own.get('controller', {}))
        node_path = add(f'{prefix}controller_node.yaml', contract.CONTROLLER_NODE,
                        node_values, 'node parameters of the run')
        clock = _publishes_clock(i)
        sim_values = sim_parameters(cfg, options.lockstep, exit_at_end=duration > 0,
                                    wait_for=_sim_waits(options.record, clock,
                                                        multi and options.lockstep
                                                        and not clock))
        sim_values['start_timeout'] = start_timeout
        if duration == 0:
            sim_values['duration'] = 0.0        # until stopped
        if not options.lockstep:
            sim_values['real_time_factor'] = float(options.real_time_factor)
        if multi:
            # One time for all vehicles: the others step on the first simulator's clock
            # (lockstep: it also waits for their states of each period).
            sim_values[PUBLISH_CLOCK_PARAM] = clock
            if clock and options.lockstep:
                sim_values[LOCKSTEP_PEERS_PARAM] = list(namespaces[1:])
            if not clock:
                sim_values['use_sim_time'] = True
        sim_values.update(own.get('simulator', {}))      # the vehicle's own win
        sim_path = add(f'{prefix}simulator.yaml', contract.SIMULATOR_NODE, sim_values,
                       f'the scenario {scenario_file.name}')
        key = f'{ns.strip("/")}/' if multi else ''
        if i == 0:
            inputs['controller_params'] = law_path
        inputs[f'{key}controller_node_params'] = node_path
        inputs[f'{key}simulator_params'] = sim_path
        if multi:
            inputs[f'{key}controller_params'] = law_path
        vehicle_procs.append(NodeRun(f'{label}controller', contract.CONTROLLER_NODE, ns,
                                     (law_path, node_path)))
        vehicle_procs.append(NodeRun(f'{label}simulator', contract.SIMULATOR_NODE, ns,
                                     (sim_path,), ends_run=True))
    topics = contract.recorded_topics(namespaces)
    bag = None
    if options.record:
        bag = out / 'bag'
        base = add('recorder_base.yaml', contract.RECORDER_NODE, recorder_values,
                   'from config/recorder.yaml')
        rec_values: dict[str, Any] = {
            'output': str(bag),
            'topics': [f'{name}={msgtype}' for name, msgtype in topics.items()],
            'controller_params_file': str(inputs['controller_params']),
            'scenario_file': str(scenario_file),
            'extra_files': [f'{k}={p}' for k, p in inputs.items()
                            if k not in ('controller_params', 'scenario_file')],
        }
        rec = add('recorder.yaml', contract.RECORDER_NODE, rec_values,
                  'the run: output, topics, embedded files')
        rec_ns = namespaces[0] if not multi else ''
        processes.append(NodeRun('recorder', contract.RECORDER_NODE, rec_ns, (base, rec)))
    processes += vehicle_procs
    if duration > 0:
        pace = 1.0 if options.lockstep else 1.5 / options.real_time_factor
        run_timeout: float | None = 2 * start_timeout + 60.0 + duration * pace * len(namespaces)
    else:
        run_timeout = None
    return Plan(out=out, law=law, lockstep=options.lockstep, duration=duration,
                namespaces=namespaces, processes=tuple(processes),
                files=MappingProxyType(files), bag=bag,
                recorder_inputs=MappingProxyType(inputs),
                recorded_topics=MappingProxyType(topics if options.record else {}),
                start_timeout=start_timeout, run_timeout=run_timeout, drain_time=0.5,
                stop_timeout=stop_timeout)


def plan_run(options: RunOptions) -> Plan:
    """Claim the run directory, build the plan and write its params files."""
    out = claim_run_dir(options.out)
    try:
        plan = make_plan(replace(options, out=out), out)
    except PlanError:
        if options.out is None and not any(out.iterdir()):
            out.rmdir()             # leave no empty run directory behind
        raise
    plan.write()
    return plan


def environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return the child processes' environment: the caller's, localhost discovery by default."""
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env
