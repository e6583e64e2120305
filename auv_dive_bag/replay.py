"""Controller replay: the bag's recorded inputs through the controller runtime, offline.

The recorded ``odom`` (simulator or a vehicle's nav filter), ``reference/depth`` and
``sim/truth`` messages go, in recording order, through the event entry of
:class:`auv_dive_control.runtime.ControllerRuntime` (the controller node's own runtime:
supervisor, safe state, reference, step schedule), built from the controller parameter
files embedded in the bag: the law's file overlaid with the node-level file (as bringup
embeds it: the second ``--params-file`` wins). Nothing but the bag is needed, and there is
no second copy of the node's logic here.

* Lockstep bags (``lockstep: true``, headless bags): every state is answered as the node
  answered it; each command is compared with the recorded ``cmd/pitch_torque`` stamped
  with that state's stamp. A real-node lockstep bag replays exactly.
* Free-running bags: the node stepped on the states named by its recorded internals rows
  (``safe`` = 0, ``t`` = the state's time); the replay delivers the states in order and
  ticks right after each of those, so the runtime steps on the same states (coalescing
  and the never-re-step rule included) and its torque is compared with the row's
  ``tau_cmd``.

Receive times are the log times (the staleness they imply never changes a law step), set-
points and achieved torques apply in recording order.
"""
from __future__ import annotations

import copy
import math
import tempfile
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import yaml

from auv_dive_control import params as cparams
from auv_dive_control.errors import ParameterError
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.runtime import RUNTIME_INTERNALS, ControllerRuntime
from auv_dive_control.runtime_config import RUNTIME_PARAMS, RuntimeConfig
from auv_dive_control.state import VehicleState
from auv_dive_ros import conversions as conv
from auv_dive_sim.scenario import load_scenario

from .errors import MissingTopicsError, ReplayError
from . import replay_input as rin
from .reader import Bag, open_bag

ODOM = 'odom'
CMD = 'cmd/pitch_torque'
REFERENCE = 'reference/depth'
TRUTH = 'sim/truth'
INTERNALS = 'controller/internals'
NODE_LABELS = RUNTIME_INTERNALS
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
    dt: float = 0.0            # nominal control period, s
    read_time: float = 0.0     # s spent reading and decoding the bag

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
        """Simulated seconds replayed per wall second of the runtime (reading excluded)."""
        span = float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0
        return span / self.wall_time if self.wall_time > 0 else float('inf')

    @property
    def total_speed(self) -> float:
        """Simulated seconds replayed per wall second, reading and decoding included."""
        span = float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0
        wall = self.wall_time + self.read_time
        return span / wall if wall > 0 else float('inf')

    def summary(self) -> str:
        """Human-readable result."""
        scale = float(np.max(np.abs(self.tau_recorded[np.isfinite(self.tau_recorded)]),
                             initial=0.0))
        return (f'controller replay ({self.law}): {self.steps} states, {self.matched} '
                f'matched commands; max |tau_replay - tau_recorded| = '
                f'{self.max_abs_diff:.3e} N m at t = {self.t_max_diff:.3f} s '
                f'(max |tau| {scale:.3g} N m); {self.speed:.0f}x real time '
                f'({self.total_speed:.0f}x with reading the bag)'
                + (f'; WARNING: {self.gaps} gap(s) in the state stream (states lost or '
                   'not recorded): commands after a gap cannot match' if self.gaps else ''))


def _embedded(bag: Bag, key: str) -> dict[str, Any] | None:
    """Return the node section of an embedded parameter file, flat (None if absent)."""
    text = bag.run_config.get(key)
    if not text:
        return None
    return copy.deepcopy(_parse_embedded(key, text))


def clear_caches() -> None:
    """Forget the parsed embedded files (each text is parsed once; for benchmarks)."""
    _parse_embedded.cache_clear()
    _parse_scenario.cache_clear()


@lru_cache(maxsize=32)
def _parse_embedded(key: str, text: str) -> dict[str, Any]:
    """Parse an embedded parameter file once per text (callers copy the result)."""
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / f'{key}.yaml'
        file.write_text(text, encoding='utf8')
        return _load(file)


def controller_params(bag: Bag, path: str | Path | None = None) -> dict[str, Any]:
    """Return the law's parameters: from ``path`` or the bag's embedded files.

    Embedded: the law's file overlaid with the node-level file (the controller node gets
    both, the node file last). Node-only entries (rate, lockstep, reference...) are
    dropped; the law's schema validates the rest in ``make_controller``.

    Raises:
        ReplayError: no parameter file embedded and none given, or it does not parse.
    """
    if path is None:
        raw = _embedded(bag, 'controller_params')
        if raw is None:
            msg = (f'bag {str(bag.path)!r} embeds no controller parameter file '
                   f'(record with controller_params_file:=...) and none was given')
            raise ReplayError(msg)
        raw.update(_embedded(bag, 'controller_node_params') or {})
    else:
        raw = _load(Path(path))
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
        merged = {p.name: p.default for p in RUNTIME_PARAMS}
        merged.update(raw)
        merged.update(node)
        return merged
    return raw


def has_node_parameters(bag: Bag) -> bool:
    """Return True if the bag embeds the controller node's own parameter file."""
    return bool(bag.run_config.get('controller_node_params'))


def _load(file: Path) -> dict[str, Any]:
    try:
        return cparams.load_params_file(file, CONTROLLER_NODE)
    except Exception as exc:
        msg = f'controller parameters: {exc}'
        raise ReplayError(msg) from exc


def scenario(bag: Bag) -> Any | None:
    """Return the embedded scenario config (auv_dive_sim ScenarioConfig) or None."""
    text = bag.run_config.get('scenario_file')
    return _parse_scenario(text) if text else None


@lru_cache(maxsize=32)
def _parse_scenario(text: str) -> Any:
    """Parse an embedded scenario once per text (the config is frozen)."""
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
    name = bag.require([topic])[topic]
    for raw, msg in bag.decoded([name]):
        f = conv.odometry_to_state_fields(msg)
        yield raw.log_time, VehicleState(f.t, f.eta, f.nu, f.z_dot)


def recorded_commands(bag: Bag, topic: str = CMD) -> dict[int, float]:
    """Return the recorded pitch torque (N m, FRD) by header stamp (ns)."""
    name = bag.require([topic])[topic]
    return {conv.stamp_to_nanoseconds(m.header.stamp): conv.wrench_to_pitch_torque(m)
            for _, m in bag.decoded([name])}


# Input events (plain tuples, recording order): (kind, log time ns, stamp ns, value, error)
# kind 0 = state (value: VehicleState, None when it does not convert; error: why),
# 1 = depth set-point (value: m), 2 = achieved torque (value: N m or None).
_STATE, _SETPOINT, _ACHIEVED = 0, 1, 2


def _read_streams(bag: Bag, state_topic: str, command_topic: str, truth: bool,
                  internals: bool, fast: bool = True
                  ) -> tuple[dict[int, float], list[tuple[int, int, int, Any, str]],
                             list[tuple[float, float]]]:
    """
    Read the bag in one pass, in recording order: only the needed topics and fields.

    Returns the commands by stamp, the input events and (``internals``) the stepped
    internals rows (t, tau_cmd); sim/truth only with ``truth``. ``fast=False`` reads
    through the bag reader and rosbags (the reference for tests and the benchmark).
    """
    names = bag.require([state_topic, command_topic])
    s_topic, c_topic = names[state_topic], names[command_topic]
    topics = [s_topic, c_topic]
    r_topic = bag.resolve(REFERENCE)
    t_topic = bag.resolve(TRUTH) if truth else None
    i_topic = bag.resolve(INTERNALS) if internals else None
    topics += [t for t in (r_topic, t_topic, i_topic) if t is not None]
    decode = {t: rin.decoder(bag.topics[t].msgtype, bag.topics[t].rihs01, fast)
              for t in topics}
    if fast:
        source: Iterable[tuple[str, int, bytes]] = rin.messages(bag, topics)
    else:
        source = ((m.topic, m.log_time, m.data) for m in bag.messages(topics))
    d_state, d_cmd = decode[s_topic], decode[c_topic]
    to_state = conv.odometry_values_to_state_fields
    to_tau = conv.wrench_values_to_pitch_torque
    state_type = VehicleState
    cmds: dict[int, float] = {}
    events: list[tuple[int, int, int, Any, str]] = []
    append = events.append
    rows: list[tuple[float, float]] = []
    n_labels = len(NODE_LABELS)
    for topic, log_time, data in source:
        if topic == s_topic:
            ns, frame, child, values = d_state(data)
            try:
                t, eta, nu, z_dot = to_state(ns, frame, child, values)
            except conv.ConversionError as exc:
                append((_STATE, log_time, ns, None, str(exc)))
                continue
            append((_STATE, log_time, ns, state_type(t, eta, nu, z_dot), ''))
        elif topic == c_topic:
            ns, frame, ty = d_cmd(data)
            try:
                cmds[ns] = to_tau(frame, ty)
            except conv.ConversionError:
                continue
        elif topic == r_topic:
            append((_SETPOINT, log_time, 0, decode[topic](data), ''))
        elif topic == t_topic:
            labels, values = decode[topic](data)
            if len(labels) != len(values):
                continue
            tau = dict(zip(labels, values)).get('tau')
            append((_ACHIEVED, log_time, 0, tau, ''))
        elif topic == i_topic:
            labels, values = decode[topic](data)
            if labels[:n_labels] == NODE_LABELS and len(values) == len(labels):
                if values[5] == 0.0:
                    rows.append((float(values[0]), float(values[4])))
    return cmds, events, rows


def achieved_torques(bag: Bag) -> list[tuple[float, float]]:
    """(t, tau) of ``sim/truth`` (label ``tau``, N m) in recording order ([] if absent)."""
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


def runtime_config(bag: Bag, reference: str = 'auto', dt: float | None = None
                   ) -> tuple[RuntimeConfig, Callable[[float], Reference] | None]:
    """Return the node's runtime parameters from the bag and an optional reference override.

    Args:
        reference: 'auto' (what the embedded node file says; without one: the set-points
            if the bag holds any, else the embedded scenario's sinusoid), 'scenario' (the
            embedded scenario's sinusoid, or the paper's), 'topic' (the set-points).
        dt: nominal control period, s (default: 1/rate_hz of the node file, else the
            scenario's).
    """
    if reference not in ('auto', 'scenario', 'topic'):
        msg = f"reference must be 'auto', 'scenario' or 'topic', got {reference!r}"
        raise ReplayError(msg)
    cfg = scenario(bag)
    values: dict[str, Any] = {'lockstep': True}
    if cfg is not None:
        values.update({'rate_hz': float(cfg.control_rate_hz),
                       'reference.mean': float(cfg.ref_mean),
                       'reference.amplitude': float(cfg.ref_amplitude),
                       'reference.omega': float(cfg.ref_omega)})
    node = has_node_parameters(bag)
    if node:
        values.update(node_parameters(bag))
    if dt is not None:
        if not (math.isfinite(dt) and dt > 0):
            msg = f'control period dt must be > 0 s, got {dt}'
            raise ReplayError(msg)
        values['rate_hz'] = 1.0 / dt
    r_topic = bag.resolve(REFERENCE)
    has_points = r_topic is not None and bag.topics[r_topic].count > 0
    if reference == 'topic' or (reference == 'auto' and not node and has_points):
        values['reference.mode'] = 'topic'
    override = None
    if reference == 'scenario':
        values['reference.mode'] = 'sinusoid'
        override = cfg.reference() if cfg is not None else SinusoidReference()
    try:
        return RuntimeConfig.from_values(values), override
    except ParameterError as exc:
        msg = f'controller node parameters from {str(bag.path)!r}: {exc}'
        raise ReplayError(msg) from exc


def replay_controller(bag: str | Path | Bag, params_file: str | Path | None = None,
                      reference: str | Callable[[float], Any] = 'auto',
                      state_topic: str = ODOM, command_topic: str = CMD,
                      dt: float | None = None, fast_read: bool = True) -> ReplayResult:
    """Replay the bag's recorded inputs through the controller runtime; compare commands.

    Args:
        bag: bag path or an opened Bag.
        params_file: controller params YAML to use instead of the embedded ones.
        reference: 'auto' | 'scenario' | 'topic' (see :func:`runtime_config`) or a
            callable ``t -> Reference`` that replaces the reference.
        state_topic, command_topic: topic names (relative names match any namespace).
        dt: nominal control period, s (default: the embedded node file's 1/rate_hz).
        fast_read: read only the needed fields straight from the MCAP records
            (:mod:`auv_dive_bag.replay_input`); False decodes whole messages with rosbags
            through the bag reader (same inputs, slower; for comparison).

    Raises:
        MissingTopicsError: the bag lacks the state or command topic (named).
        ReplayError: no controller parameters, or they do not validate.
    """
    bag = bag if isinstance(bag, Bag) else open_bag(bag)
    bag.require([state_topic, command_topic])
    params = controller_params(bag, params_file)
    config, override = runtime_config(bag, reference if isinstance(reference, str)
                                      else 'auto', dt)
    if callable(reference):
        override = reference
    try:
        rt = ControllerRuntime.from_params(params, config, reference=override)
    except Exception as exc:
        msg = f'controller parameters from {str(bag.path)!r}: {exc}'
        raise ReplayError(msg) from exc
    t_read = time.perf_counter()
    cmds, events, rows = _read_streams(bag, state_topic, command_topic,
                                       config.use_achieved_torque, not config.lockstep,
                                       fast_read)
    read_time = time.perf_counter() - t_read
    n_states = sum(e[0] == _STATE for e in events)
    if not any(e[0] == _STATE and e[3] is not None for e in events):
        raise MissingTopicsError(f'bag {str(bag.path)!r} has no readable {state_topic}',
                                 [state_topic])
    names = rt.internal_names
    t_out: list[float] = []
    tau_out: list[float] = []
    rec: list[float] = []
    ints: list[np.ndarray] = []
    nan = float('nan')
    lockstep = config.lockstep
    step_at = {round(t * 1e9): tau for t, tau in rows}
    start = time.perf_counter()
    on_state, on_tick = rt.on_state, rt.on_tick
    for kind, log_time, stamp, value, error in events:
        rx = log_time * 1e-9
        if kind == _SETPOINT:
            rt.on_reference(value, rx)
            continue
        if kind == _ACHIEVED:
            rt.on_achieved_torque(value)
            continue
        cmd = on_state(stamp, value, rx, None, error)
        if lockstep:
            t_out.append(stamp * 1e-9)
            tau_out.append(cmd.tau if cmd is not None else nan)
            rec.append(cmds.get(stamp, nan))
            ints.append(cmd.internals if cmd is not None and cmd.internals is not None
                        else np.full(len(names), nan))
            continue
        recorded = step_at.get(stamp)
        if recorded is None:
            continue
        cmd = on_tick(rx, stamp)
        t_out.append(stamp * 1e-9)
        tau_out.append(cmd.tau if cmd is not None and cmd.stepped else nan)
        rec.append(recorded)
        ints.append(cmd.internals if cmd is not None and cmd.internals is not None
                    else np.full(len(names), nan))
    wall = time.perf_counter() - start
    return ReplayResult(str(params.get('law', 'robust')), np.array(t_out), np.array(tau_out),
                        np.array(rec), n_states, wall,
                        np.array(ints) if ints else np.zeros((0, len(names))), names,
                        config.period, read_time)
