"""Controller replay: run a bag's recorded state stream through the controller core offline.

The ``odom`` stream (simulator or a vehicle's nav filter) is converted with
``auv_dive_ros.conversions.odometry_to_state_fields`` (the controller node's own
conversion), stepped through ``auv_dive_control.laws.make_controller`` built from the
controller parameter files embedded in the bag, and each command is compared with the
recorded ``cmd/pitch_torque`` stamped with the same state time (lockstep stamps the
command with the state's ``t_k``). Nothing but the bag is needed.

What the controller node does is mirrored step by step (auv_dive_control.node):

* parameters: the law's file (``controller_params``) overlaid with the node-level file
  (``controller_node_params``, as bringup embeds it: the second ``--params-file`` wins);
* ``dt`` = 1 / ``rate_hz`` of the node file (else the scenario's control period);
* reference: the node's ``reference.mode``: its sinusoid (``reference.mean``,
  ``.amplitude``, ``.omega``), or the ``reference/depth`` set-points through the
  prefilter (started at the first state's depth, stepped by ``dt``); without a node file
  the embedded scenario's sinusoid;
* ``tau_achieved``: None, or with ``use_achieved_torque`` the latest ``sim/truth`` ``tau``
  recorded for an earlier state (lockstep: one period old);
* safe state: a state that does not convert (NaN, unknown frame) or whose stamp does not
  increase is answered with zero torque and freezes adaptation until the next good
  state; a non-finite law output resets the law.
"""
from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, NamedTuple

import numpy as np

from .errors import MissingTopicsError, ReplayError
from .reader import Bag, open_bag

ODOM = 'odom'
CMD = 'cmd/pitch_torque'
REFERENCE = 'reference/depth'
TRUTH = 'sim/truth'
CONTROLLER_NODE = 'auv_dive_controller'
SIMULATOR_NODE = 'auv_dive_simulator'


@dataclass
class ReplayResult:
    """Replayed vs recorded pitch torque at every matched control instant."""

    law: str
    t: np.ndarray              # control instants, s
    tau_replay: np.ndarray     # N m
    tau_recorded: np.ndarray   # N m (NaN where no command was recorded for t_k)
    steps: int                 # states replayed
    wall_time: float           # s spent stepping the controller
    internals: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    internal_names: tuple[str, ...] = ()
    dt: float = 0.0            # control period used, s

    @property
    def gaps(self) -> int:
        """Breaks in the state stream (a step of more than 1.5 dt): lost or missing states.

        The controller after a gap has not seen what the recorded one saw, so commands
        after it are not expected to match.
        """
        if len(self.t) < 2 or not self.dt > 0:
            return 0
        return int(np.count_nonzero(np.diff(self.t) > 1.5 * self.dt))

    @property
    def matched(self) -> int:
        """Control instants with a recorded command."""
        return int(np.count_nonzero(np.isfinite(self.tau_recorded)))

    @property
    def max_abs_diff(self) -> float:
        """Largest |replayed - recorded| torque over matched instants, N m (NaN if none)."""
        ok = np.isfinite(self.tau_recorded)
        if not np.any(ok):
            return float('nan')
        return float(np.max(np.abs(self.tau_replay[ok] - self.tau_recorded[ok])))

    @property
    def t_max_diff(self) -> float:
        """Time of the largest difference, s."""
        ok = np.isfinite(self.tau_recorded)
        if not np.any(ok):
            return float('nan')
        diff = np.where(ok, np.abs(self.tau_replay - np.nan_to_num(self.tau_recorded)), -1.0)
        return float(self.t[int(np.argmax(diff))])

    @property
    def speed(self) -> float:
        """Simulated seconds replayed per wall second."""
        span = float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0
        return span / self.wall_time if self.wall_time > 0 else float('inf')

    def summary(self) -> str:
        """Human-readable result."""
        scale = float(np.max(np.abs(self.tau_recorded[np.isfinite(self.tau_recorded)]),
                             initial=0.0))
        return (f'controller replay ({self.law}): {self.steps} states, {self.matched} '
                f'matched commands; max |tau_replay - tau_recorded| = '
                f'{self.max_abs_diff:.3e} N m at t = {self.t_max_diff:.3f} s '
                f'(max |tau| {scale:.3g} N m); {self.speed:.0f}x real time'
                + (f'; WARNING: {self.gaps} gap(s) in the state stream (states lost or '
                   'not recorded): commands after a gap cannot match' if self.gaps else ''))


def _embedded(bag: Bag, key: str) -> dict[str, Any] | None:
    """Return the node section of an embedded parameter file, flat (None if absent)."""
    from auv_dive_control import params as cparams

    text = bag.run_config.get(key)
    if not text:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / f'{key}.yaml'
        file.write_text(text, encoding='utf8')
        return _load(cparams, file)


def controller_params(bag: Bag, path: str | Path | None = None) -> dict[str, Any]:
    """Return the law's parameters: from ``path`` or the bag's embedded files.

    Embedded: the law's file overlaid with the node-level file (the controller node gets
    both, the node file last). Node-only entries (rate, lockstep, reference...) are
    dropped; the law's schema validates the rest in ``make_controller``.

    Raises:
        ReplayError: no parameter file embedded and none given, or it does not parse.
    """
    from auv_dive_control import params as cparams

    if path is None:
        raw = _embedded(bag, 'controller_params')
        if raw is None:
            msg = (f'bag {str(bag.path)!r} embeds no controller parameter file '
                   f'(record with controller_params_file:=...) and none was given')
            raise ReplayError(msg)
        raw.update(_embedded(bag, 'controller_node_params') or {})
    else:
        raw = _load(cparams, Path(path))
    law = raw.get('law', 'robust')
    try:
        names = {s.name for s in cparams.schema(law)}
    except Exception as exc:
        msg = f'controller parameters: {exc}'
        raise ReplayError(msg) from exc
    return {k: v for k, v in raw.items() if k in names}


def node_parameters(bag: Bag) -> dict[str, Any]:
    """Return the controller node's embedded parameters: law file, then the node file.

    Node-level entries missing from both take the node's defaults only when the node file
    is embedded (``{}`` if no controller file is embedded at all).
    """
    raw = _embedded(bag, 'controller_params') or {}
    node = _embedded(bag, 'controller_node_params')
    if node is not None:
        from auv_dive_control.node import NODE_PARAMS
        merged = {p.name: p.default for p in NODE_PARAMS}
        merged.update(raw)
        merged.update(node)
        return merged
    return raw


def has_node_parameters(bag: Bag) -> bool:
    """Return True if the bag embeds the controller node's own parameter file."""
    return bool(bag.run_config.get('controller_node_params'))


def _load(cparams: Any, file: Path) -> dict[str, Any]:
    try:
        return cparams.load_params_file(file, CONTROLLER_NODE)
    except Exception as exc:
        msg = f'controller parameters: {exc}'
        raise ReplayError(msg) from exc


def scenario(bag: Bag) -> Any | None:
    """Return the embedded scenario config (auv_dive_control ScenarioConfig) or None."""
    from auv_dive_sim.scenario import load_scenario

    text = bag.run_config.get('scenario_file')
    if not text:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / 'scenario.yaml'
        file.write_text(text, encoding='utf8')
        try:
            return load_scenario(file)
        except Exception as exc:
            msg = f'embedded scenario: {exc}'
            raise ReplayError(msg) from exc


def simulator_parameters(bag: Bag) -> dict[str, Any]:
    """Return the simulator's embedded parameters as a flat dict ({} if not embedded)."""
    import yaml

    text = bag.run_config.get('simulator_params')
    if not text:
        return {}
    try:
        data = yaml.safe_load(text) or {}
        out: dict[str, Any] = {}
        for key in ('/**', SIMULATOR_NODE, '/' + SIMULATOR_NODE):   # bring-up keys '/**'
            out.update((data.get(key) or {}).get('ros__parameters', {}))
        return out
    except (yaml.YAMLError, AttributeError) as exc:
        msg = f'embedded simulator parameters: {exc}'
        raise ReplayError(msg) from exc


def control_period(bag: Bag) -> float | None:
    """Return the control period, s: 1/``rate_hz`` of the node file, else the scenario's."""
    if has_node_parameters(bag):
        return 1.0 / float(node_parameters(bag)['rate_hz'])
    cfg = scenario(bag)
    return cfg.control_period if cfg is not None else None


def states(bag: Bag, topic: str = ODOM) -> Iterable[tuple[int, Any]]:
    """Yield (log time ns, VehicleState) of every readable state message, in order."""
    from auv_dive_control.state import VehicleState
    from auv_dive_ros.conversions import odometry_to_state_fields

    name = bag.require([topic])[topic]
    for raw, msg in bag.decoded([name]):
        f = odometry_to_state_fields(msg)
        yield raw.log_time, VehicleState(f.t, f.eta, f.nu, f.z_dot)


def recorded_commands(bag: Bag, topic: str = CMD) -> dict[int, float]:
    """Return the recorded pitch torque (N m, FRD) by header stamp (ns)."""
    from auv_dive_ros.conversions import stamp_to_nanoseconds, wrench_to_pitch_torque

    name = bag.require([topic])[topic]
    return {stamp_to_nanoseconds(m.header.stamp): wrench_to_pitch_torque(m)
            for _, m in bag.decoded([name])}


class _State(NamedTuple):
    log_time: int     # ns
    stamp: int        # header stamp, ns
    fields: Any       # conversions.StateFields, or None when it does not convert
    error: str        # why it does not convert ('' if it does)


def _read_streams(bag: Bag, state_topic: str, command_topic: str
                  ) -> tuple[dict[int, float], list[_State]]:
    """Read states and commands in one pass over the bag (bad states kept, flagged)."""
    from auv_dive_ros import conversions as conv

    names = bag.require([state_topic, command_topic])
    cmds: dict[int, float] = {}
    logged: list[_State] = []
    for raw, msg in bag.decoded([names[state_topic], names[command_topic]]):
        ns = conv.stamp_to_nanoseconds(msg.header.stamp)
        if raw.topic == names[state_topic]:
            try:
                logged.append(_State(raw.log_time, ns, conv.odometry_to_state_fields(msg),
                                     ''))
            except conv.ConversionError as exc:
                logged.append(_State(raw.log_time, ns, None, str(exc)))
        else:
            try:
                cmds[ns] = conv.wrench_to_pitch_torque(msg)
            except conv.ConversionError:
                continue
    return cmds, logged


def achieved_torques(bag: Bag) -> list[tuple[float, float]]:
    """(t, tau) of ``sim/truth`` (label ``tau``, N m) in recording order ([] if absent)."""
    from auv_dive_ros import conversions as conv

    topic = bag.resolve(TRUTH)
    out: list[tuple[float, float]] = []
    if topic is None:
        return out
    for _, m in bag.decoded([topic]):
        try:
            d = conv.labelled_array_to_dict(m)
        except conv.ConversionError:
            continue
        if 't' in d and 'tau' in d and math.isfinite(d['tau']):
            out.append((d['t'], d['tau']))
    return out


def reference_function(bag: Bag, kind: str = 'auto') -> Callable[[float], Any]:
    """Return ``t -> Reference`` for the replay.

    Args:
        kind: 'scenario' (embedded scenario's sinusoid, or the paper's default one),
            'topic' (reference/depth set-points through the prefilter), 'auto' (what the
            embedded node file says: its sinusoid or the set-points; without a node file,
            topic if the bag holds set-points, else scenario).
    """
    from auv_dive_control.reference import SinusoidReference

    if kind not in ('auto', 'scenario', 'topic'):
        msg = f"reference must be 'auto', 'scenario' or 'topic', got {kind!r}"
        raise ReplayError(msg)
    node = node_parameters(bag)
    has_topic = bag.resolve(REFERENCE) is not None and bag.topics[
        bag.resolve(REFERENCE)].count > 0
    if kind == 'auto' and has_node_parameters(bag):
        if node['reference.mode'] == 'sinusoid':
            return SinusoidReference(float(node['reference.mean']),
                                     float(node['reference.amplitude']),
                                     float(node['reference.omega']))
        kind = 'topic'
    if kind == 'topic' or (kind == 'auto' and has_topic):
        points: list[tuple[int, float]] = []
        if has_topic:
            name = bag.require([REFERENCE])[REFERENCE]
            points = [(raw.log_time, float(m.data)) for raw, m in bag.decoded([name])
                      if math.isfinite(float(m.data))]
        omega = float(node.get('reference.prefilter_omega', 0.1))
        return TopicReference(points, omega, control_period(bag) or 0.02)
    cfg = scenario(bag)
    return cfg.reference() if cfg is not None else SinusoidReference()


class TopicReference:
    """Depth set-points (log time ns, m) through the prefilter, as the controller node does.

    The prefilter starts at the first state's depth; a set-point applies from the first
    state recorded after it (by log time); before any set-point the target is the depth
    of the first state; every call steps the filter by the control period ``dt``.
    """

    def __init__(self, points: list[tuple[int, float]], omega: float, dt: float) -> None:
        self.points = points
        self.omega = float(omega)
        self.dt = float(dt)
        self.filter: Any = None
        self._i = -1
        self._hold: float | None = None

    def at(self, t: float, log_time: int, z: float) -> Any:
        """Return the reference for the state at t (s), logged at ``log_time`` (ns), z (m)."""
        from auv_dive_control.reference import ReferencePrefilter

        if self.filter is None:
            self.filter = ReferencePrefilter(self.omega, z)
        while self._i + 1 < len(self.points) and self.points[self._i + 1][0] <= log_time:
            self._i += 1
        if self._hold is None:
            self._hold = z
        target = self.points[self._i][1] if self._i >= 0 else self._hold
        return self.filter.step(target, self.dt)

    def __call__(self, t: float) -> Any:
        """Return the reference at t (s) without a log time (first set-point's depth)."""
        return self.at(t, -1, self.points[0][1] if self.points else 0.0)


def replay_controller(bag: str | Path | Bag, params_file: str | Path | None = None,
                      reference: str | Callable[[float], Any] = 'auto',
                      state_topic: str = ODOM, command_topic: str = CMD,
                      dt: float | None = None) -> ReplayResult:
    """Replay the bag's state stream through the controller and compare the commands.

    Args:
        bag: bag path or an opened Bag.
        params_file: controller params YAML to use instead of the embedded ones.
        reference: 'auto' | 'scenario' | 'topic' (see :func:`reference_function`) or a
            callable ``t -> Reference``.
        state_topic, command_topic: topic names (relative names match any namespace).
        dt: control period passed to ``step``, s; default the embedded node file's
            1/rate_hz, else the scenario's, else the median state interval.

    Raises:
        MissingTopicsError: the bag lacks the state or command topic (named).
        ReplayError: no controller parameters, or they do not validate.
    """
    from auv_dive_control.laws import make_controller
    from auv_dive_control.state import VehicleState

    bag = bag if isinstance(bag, Bag) else open_bag(bag)
    bag.require([state_topic, command_topic])
    params = controller_params(bag, params_file)
    try:
        controller = make_controller(params)
    except Exception as exc:
        msg = f'controller parameters from {str(bag.path)!r}: {exc}'
        raise ReplayError(msg) from exc
    ref_fn = reference if callable(reference) else reference_function(bag, reference)
    cmds, logged = _read_streams(bag, state_topic, command_topic)
    if not any(s.fields is not None for s in logged):
        raise MissingTopicsError(f'bag {str(bag.path)!r} has no readable {state_topic}',
                                 [state_topic])
    if dt is None:
        dt = control_period(bag)
        if dt is None:
            good = [s.fields.t for s in logged if s.fields is not None]
            dt = float(np.median(np.diff(good))) if len(good) > 1 else 0.02
    if not (math.isfinite(dt) and dt > 0):
        msg = f'control period dt must be > 0 s, got {dt}'
        raise ReplayError(msg)
    if isinstance(ref_fn, TopicReference):
        ref_fn.dt = dt
    achieved = (achieved_torques(bag) if node_parameters(bag).get('use_achieved_torque')
                else [])
    n = len(logged)
    t = np.empty(n)
    tau = np.empty(n)
    rec = np.full(n, np.nan)
    names = tuple(controller.internal_names)
    ints = np.full((n, len(names)), np.nan)
    start = time.perf_counter()
    at = ref_fn.at if isinstance(ref_fn, TopicReference) else None
    last_ns: int | None = None
    frozen = False
    i_ach = 0
    tau_ach: float | None = None
    for k, s in enumerate(logged):
        t[k] = s.stamp * 1e-9
        got = cmds.get(s.stamp)
        if got is not None:
            rec[k] = got
        f = s.fields
        if f is None or (last_ns is not None and s.stamp <= last_ns):
            # The node's safe state: zero torque, adaptation frozen (same stamp answered).
            if not frozen:
                controller.freeze(True)
                frozen = True
            tau[k] = 0.0
            continue
        last_ns = s.stamp
        if frozen:
            controller.freeze(False)
            frozen = False
        while i_ach < len(achieved) and achieved[i_ach][0] < f.t:
            tau_ach = achieved[i_ach][1]
            i_ach += 1
        state = VehicleState(f.t, f.eta, f.nu, f.z_dot, tau_ach)
        ref = at(f.t, s.log_time, float(f.eta[2])) if at is not None else ref_fn(f.t)
        tau[k] = controller.step(state, ref, dt)
        ints[k] = controller.internals()
        if not (math.isfinite(tau[k]) and np.all(np.isfinite(ints[k]))):
            controller.reset()
            controller.freeze(True)
            frozen = True
            tau[k] = 0.0
    wall = time.perf_counter() - start
    return ReplayResult(str(params.get('law', 'robust')), t, tau, rec, n, wall, ints, names,
                        float(dt))
