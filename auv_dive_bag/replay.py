"""Controller replay: run a bag's recorded state stream through the controller core offline.

The ``odom`` stream (simulator or a vehicle's nav filter) is converted with
``auv_dive_interfaces.conversions.odometry_to_state_fields`` (the controller node's own
conversion), stepped through ``auv_dive_control.laws.make_controller`` built from the
controller parameter file embedded in the bag, and each command is compared with the
recorded ``cmd/pitch_torque`` stamped with the same state time (lockstep stamps the
command with the state's ``t_k``). Nothing but the bag is needed.

Reference: the scenario's sinusoid (4.2) from the embedded scenario file; when the bag
holds ``reference/depth`` set-points they are fed through the controller's prefilter
instead (``reference.source`` = 'topic'), as the controller node does.
"""
from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from .errors import MissingTopicsError, ReplayError
from .reader import Bag, open_bag

ODOM = 'odom'
CMD = 'cmd/pitch_torque'
REFERENCE = 'reference/depth'
CONTROLLER_NODE = 'auv_dive_controller'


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
                f'(max |tau| {scale:.3g} N m); {self.speed:.0f}x real time')


def controller_params(bag: Bag, path: str | Path | None = None) -> dict[str, Any]:
    """Return the controller parameters: from ``path`` or the bag's embedded file.

    Node-only entries of the file (rate, lockstep, topics...) are dropped; the law's
    schema validates the rest in ``make_controller``.

    Raises:
        ReplayError: no parameter file embedded and none given, or it does not parse.
    """
    from auv_dive_control import params as cparams

    if path is None:
        text = bag.run_config.get('controller_params')
        if not text:
            msg = (f'bag {str(bag.path)!r} embeds no controller parameter file '
                   f'(record with controller_params_file:=...) and none was given')
            raise ReplayError(msg)
        with tempfile.TemporaryDirectory() as tmp:
            file = Path(tmp) / 'controller.yaml'
            file.write_text(text, encoding='utf8')
            raw = _load(cparams, file)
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
    """All entries of the embedded controller file's node section (incl. node-only ones)."""
    from auv_dive_control import params as cparams

    text = bag.run_config.get('controller_params')
    if not text:
        return {}
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / 'controller.yaml'
        file.write_text(text, encoding='utf8')
        return _load(cparams, file)


def _load(cparams: Any, file: Path) -> dict[str, Any]:
    try:
        return cparams.load_params_file(file, CONTROLLER_NODE)
    except Exception as exc:
        msg = f'controller parameters: {exc}'
        raise ReplayError(msg) from exc


def scenario(bag: Bag) -> Any | None:
    """Return the embedded scenario config (auv_dive_control ScenarioConfig) or None."""
    from auv_dive_control.scenario import load_scenario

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


def states(bag: Bag, topic: str = ODOM) -> Iterable[tuple[int, Any]]:
    """Yield (log time ns, VehicleState) of every readable state message, in order."""
    from auv_dive_control.state import VehicleState
    from auv_dive_interfaces.conversions import odometry_to_state_fields

    name = bag.require([topic])[topic]
    for raw, msg in bag.decoded([name]):
        f = odometry_to_state_fields(msg)
        yield raw.log_time, VehicleState(f.t, f.eta, f.nu, f.z_dot)


def recorded_commands(bag: Bag, topic: str = CMD) -> dict[int, float]:
    """Return the recorded pitch torque (N m, FRD) by header stamp (ns)."""
    from auv_dive_interfaces.conversions import stamp_to_nanoseconds, wrench_to_pitch_torque

    name = bag.require([topic])[topic]
    return {stamp_to_nanoseconds(m.header.stamp): wrench_to_pitch_torque(m)
            for _, m in bag.decoded([name])}


def _read_streams(bag: Bag, state_topic: str, command_topic: str
                  ) -> tuple[dict[int, float], list[tuple[int, Any]]]:
    """Read states and commands in one pass over the bag."""
    from auv_dive_control.state import VehicleState
    from auv_dive_interfaces import conversions as conv

    names = bag.require([state_topic, command_topic])
    cmds: dict[int, float] = {}
    logged: list[tuple[int, Any]] = []
    for raw, msg in bag.decoded([names[state_topic], names[command_topic]]):
        if raw.topic == names[state_topic]:
            f = conv.odometry_to_state_fields(msg)
            logged.append((raw.log_time, VehicleState(f.t, f.eta, f.nu, f.z_dot)))
        else:
            cmds[conv.stamp_to_nanoseconds(msg.header.stamp)] = conv.wrench_to_pitch_torque(msg)
    return cmds, logged


def reference_function(bag: Bag, kind: str = 'auto') -> Callable[[float], Any]:
    """Return ``t -> Reference`` for the replay.

    Args:
        kind: 'scenario' (embedded scenario's sinusoid, or the paper's default one),
            'topic' (reference/depth set-points through the prefilter), 'auto' (topic if
            the bag holds set-points, else scenario).
    """
    from auv_dive_control.reference import SinusoidReference

    has_topic = bag.resolve(REFERENCE) is not None and bag.topics[
        bag.resolve(REFERENCE)].count > 0
    if kind == 'topic' or (kind == 'auto' and has_topic):
        name = bag.require([REFERENCE])[REFERENCE]
        points = [(raw.log_time, float(m.data)) for raw, m in bag.decoded([name])]
        node = node_parameters(bag)
        omega = float(node.get('reference.omega', node.get('prefilter_omega', 0.1)))
        return TopicReference(points, omega)
    cfg = scenario(bag)
    return cfg.reference() if cfg is not None else SinusoidReference()


class TopicReference:
    """Depth set-points (log time ns, m) through the prefilter, stepped per state.

    A set-point applies from the first state recorded after it (by log time); call
    :meth:`at` with the state's time and log time, or the instance with ``t`` only
    (then the latest set-point received so far by ``t`` is not known: the first is used).
    """

    def __init__(self, points: list[tuple[int, float]], omega: float) -> None:
        from auv_dive_control.reference import ReferencePrefilter

        self.points = points
        self.filter = ReferencePrefilter(omega, points[0][1])
        self._i = 0
        self._t: float | None = None

    def at(self, t: float, log_time: int) -> Any:
        """Return the reference at state time t (s) for a state logged at ``log_time`` (ns)."""
        while self._i + 1 < len(self.points) and self.points[self._i + 1][0] <= log_time:
            self._i += 1
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        return self.filter.step(self.points[self._i][1], dt)

    def __call__(self, t: float) -> Any:
        return self.at(t, -1)


def replay_controller(bag: str | Path | Bag, params_file: str | Path | None = None,
                      reference: str | Callable[[float], Any] = 'auto',
                      state_topic: str = ODOM, command_topic: str = CMD,
                      dt: float | None = None) -> ReplayResult:
    """Replay the bag's state stream through the controller and compare the commands.

    Args:
        bag: bag path or an opened Bag.
        params_file: controller params YAML to use instead of the embedded one.
        reference: 'auto' | 'scenario' | 'topic' (see :func:`reference_function`) or a
            callable ``t -> Reference``.
        state_topic, command_topic: topic names (relative names match any namespace).
        dt: control period passed to ``step``, s; default the embedded scenario's
            1/control_rate_hz, else the median state interval.

    Raises:
        MissingTopicsError: the bag lacks the state or command topic (named).
        ReplayError: no controller parameters, or they do not validate.
    """
    from auv_dive_control.laws import make_controller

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
    state_list = [s for _, s in logged]
    if dt is None:
        cfg = scenario(bag)
        if cfg is not None:
            dt = cfg.control_period
        elif len(state_list) > 1:
            dt = float(np.median(np.diff([s.t for s in state_list])))
        else:
            dt = 0.02
    if not (math.isfinite(dt) and dt > 0):
        msg = f'control period dt must be > 0 s, got {dt}'
        raise ReplayError(msg)
    n = len(state_list)
    t = np.empty(n)
    tau = np.empty(n)
    rec = np.full(n, np.nan)
    names = tuple(controller.internal_names)
    ints = np.empty((n, len(names)))
    start = time.perf_counter()
    at = ref_fn.at if isinstance(ref_fn, TopicReference) else None
    for k, (log_time, s) in enumerate(logged):
        t[k] = s.t
        ref = at(s.t, log_time) if at is not None else ref_fn(s.t)
        tau[k] = controller.step(s, ref, dt)
        ints[k] = controller.internals()
        got = cmds.get(round(s.t * 1e9))
        if got is not None:
            rec[k] = got
    wall = time.perf_counter() - start
    if n == 0:
        raise MissingTopicsError(f'bag {str(bag.path)!r} has no readable {state_topic}',
                                 [state_topic])
    return ReplayResult(str(params.get('law', 'robust')), t, tau, rec, n, wall, ints, names)
