"""
The controller runtime: everything between "a state arrived" and "a command leaves" (pure).

One :class:`ControllerRuntime` holds the law (through the scalar facade
``auv_dive_control.laws``), the reference source, the state supervisor, the step
schedule, the safe state, the lifecycle flag and the health facts. The controller node,
bag replay, the headless bag writer and the closed loop all drive this one object, so
their commands agree by construction.

Entries
-------
Headless (closed loop, replay of a lockstep run, headless bag writer)::

    runtime = ControllerRuntime.headless(law_params, rate_hz, reference=cfg.reference())
    out = runtime.control(state)       # one new state -> the law steps exactly once
    out.tau, out.ref, out.internals, out.safe

Events (the node; replay of a node's bag)::

    cmd = runtime.on_state(stamp_ns, state_or_None, receive_time, source_id, error, clock_ns)
    runtime.on_reference(z_m, receive_time); runtime.on_achieved_torque(tau)
    cmd = runtime.on_tick(now, stamp_ns)          # free-running timer
    runtime.check(now); runtime.poll_health(now); runtime.health(now)

Step schedule: lockstep steps on arrival (``on_state`` returns the answer); free-running
keeps the latest accepted state (coalescing: the latest wins) and ``on_tick`` steps it
once; a tick without a new state holds the last command and never re-steps. ``dt`` of a
step is the stamp difference to the previous step, clamped to [0.01, 5] periods (the
nominal period for the first step of an episode).

Safe state (zero torque, adaptation frozen, the law not stepped) on every rejected state
of :data:`auv_dive_control.supervisor.SAFE_KINDS`, on a stale stream (no accepted state
for ``state_timeout`` on the caller's monotonic clock) and on a non-finite law output (the
law is reset); the next accepted state resumes control. Repeated stamps hold the last
command; a second publisher's states are ignored. A new episode (source restart or
switch, confirmed clock jump) restarts the reference at the current depth and resets the
law (``estimates_on_restart``), within the state that showed it.

Internals row (:attr:`ControllerRuntime.internal_names`): ``t, z_d, z_d_dot, z_d_ddot,
tau_cmd, safe`` then the law's names; one row per law step (``t`` = the state's time) and
one per safe command (``t`` = the command's time, ``safe`` = 1, the law's last internals).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable, Hashable, Mapping, NamedTuple

import numpy as np

from auv_dive_control.errors import ParameterError
from auv_dive_control.health import (DiagnosticsGate, HealthFacts, HealthReport, Throttle,
                                     evaluate)
from auv_dive_control.laws import Controller, make_controller
from auv_dive_control.params import ControllerParams
from auv_dive_control.reference import (Reference, ReferenceSource, ShapedReference,
                                        SinusoidReference)
from auv_dive_control.runtime_config import RuntimeConfig
from auv_dive_control.state import VehicleState
from auv_dive_control.supervisor import (ACCEPTED_KINDS, HOLD_KINDS, KIND_TEXT,
                                         NEW_EPISODE_KINDS, StateSupervisor, Verdict)

__all__ = ['ControllerRuntime', 'ControlOutput', 'Command', 'RUNTIME_INTERNALS',
           'RuntimeConfig', 'HealthReport', 'DiagnosticsGate']

#: the runtime's columns in front of the law's internals
RUNTIME_INTERNALS: tuple[str, ...] = ('t', 'z_d', 'z_d_dot', 'z_d_ddot', 'tau_cmd', 'safe')

_NS = 1_000_000_000
_DT_MIN, _DT_MAX = 0.01, 5.0          # step dt bounds, in periods
_LOG_PERIOD = 5.0                     # s between two logs of one kind
_SAFE_TEXT = dict(KIND_TEXT, stale='state stale (no accepted state within state_timeout)',
                  law_fault='law output not finite (law reset)')

LogFn = Callable[[str, str], None]


class ControlOutput(NamedTuple):
    """
    Result of :meth:`ControllerRuntime.control`.

    The torque (N m, FRD, + nose up), the reference used, the internals row
    (:attr:`ControllerRuntime.internal_names`) and whether the output is the safe state.
    """

    tau: float
    ref: Reference
    internals: np.ndarray
    safe: bool


class Command(NamedTuple):
    """A command to publish.

    ``tau`` N m (FRD, + nose up); ``stamp_ns`` its stamp (lockstep: the answered state's,
    free-running: the tick's); ``safe`` the safe state (zero torque); ``stepped`` the law
    stepped for it; ``internals`` the row to publish with it (None for a held command);
    ``ref`` the reference of the step (None if the law did not step).
    """

    tau: float
    stamp_ns: int
    safe: bool
    stepped: bool
    internals: np.ndarray | None
    ref: Reference | None = None


def _no_log(level: str, text: str) -> None:
    """Drop a log line (default sink)."""


class ControllerRuntime:
    """
    The pure controller runtime around one law (see the module doc).

    Parameters
    ----------
    law
        a scalar law from :func:`auv_dive_control.laws.make_controller`.
    config
        runtime parameters (default :class:`RuntimeConfig`).
    reference
        optional ``t -> Reference`` that overrides the configured reference mode.
    log
        ``log(level, text)`` sink, level one of 'debug', 'info', 'warn', 'error';
        lines are per change and throttled (at most one per kind per 5 s).
    active
        start engaged (default) or inactive (a managed node after configure: nothing
        is commanded until :meth:`activate`).

    """

    def __init__(self, law: Controller, config: RuntimeConfig | None = None, *,
                 reference: Callable[[float], Reference] | None = None,
                 log: LogFn | None = None, active: bool = True) -> None:
        self.law = law
        self.config = config or RuntimeConfig()
        c = self.config
        self.reference = ReferenceSource(
            c.reference_mode, SinusoidReference(c.reference_mean, c.reference_amplitude,
                                                c.reference_omega),
            c.prefilter_omega, function=reference, stage=c.stage)
        self.supervisor = StateSupervisor(c.supervisor)
        self._log = log or _no_log
        self._throttle = Throttle(_LOG_PERIOD)
        self._names = RUNTIME_INTERNALS + tuple(law.internal_names)
        self._n_law = len(law.internal_names)
        self._n_row = len(self._names)
        self._period = c.period
        self._check_achieved = c.use_achieved_torque
        self.facts = HealthFacts(lockstep=c.lockstep, active=bool(active))
        self.counts: dict[str, int] = {}
        self.steps = 0
        self.restarts = 0
        self.coalesced = 0
        self.ticks = 0
        self.max_tick_gap = 0.0
        self.state_rate = 0.0
        self._safe_kind = ''
        self._safe_detail = ''
        self._frozen = False
        self._tau = 0.0
        self._tau_achieved: float | None = None
        self._last_ref: Reference | None = None
        self._last_step_ns: int | None = None
        self._new_episode = True
        self._pending: tuple[int, VehicleState] | None = None
        self._last_tick_ns: int | None = None
        self._rate_t0: float | None = None
        self._rate_n = 0
        self._health_key: tuple[int, str, str] | None = None
        self._latched: tuple[int, str, str] | None = None
        self._setpoint_rejects = 0
        self.publishers = -1              # matched state publishers (graph), -1 unknown
        names = tuple(law.internal_names)
        self._infeasible = names.index('infeasible') + 6 if 'infeasible' in names else -1
        self._dt_max = self._check_period(c)
        self._stage_params: object = None     # the law params the stage's limits are from

    @classmethod
    def from_params(cls, law_params: ControllerParams | Mapping[str, Any],
                    config: RuntimeConfig | Mapping[str, Any] | None = None, *,
                    reference: Callable[[float], Reference] | None = None,
                    log: LogFn | None = None) -> ControllerRuntime:
        """Build the law from its parameters and the runtime around it.

        ``config`` is a :class:`RuntimeConfig` or flat ROS-named values (other names are
        ignored). Raises ParameterError on a bad value (named).
        """
        if config is not None and not isinstance(config, RuntimeConfig):
            config = RuntimeConfig.from_values(config)
        return cls(make_controller(law_params), config, reference=reference, log=log)

    @classmethod
    def headless(cls, law: Controller | ControllerParams | Mapping[str, Any], rate_hz: float,
                 reference: Callable[[float], Reference] | None = None,
                 use_achieved_torque: bool = True,
                 config: RuntimeConfig | None = None) -> ControllerRuntime:
        """Return a runtime for a headless closed loop (``control(state)`` per period).

        ``law`` is a built law or its parameters; ``reference`` a ``t -> Reference``
        (default the configured sinusoid); the measured ``tau_achieved`` of each state
        reaches the law (as the old scenario runner passed it). The result of
        ``control`` equals stepping the bare law with ``dt = 1/rate_hz`` on a clean stream
        on the reference shaped by the reference stage (``config.stage``: envelope and
        governor, on by default; with both off, on the reference itself).
        """
        built = make_controller(law) if isinstance(law, (ControllerParams, Mapping)) else law
        base = config or RuntimeConfig()
        cfg = RuntimeConfig.from_values({'rate_hz': float(rate_hz), 'lockstep': True,
                                         'use_achieved_torque': use_achieved_torque}, base)
        return cls(built, cfg, reference=reference)

    # -- properties -------------------------------------------------------------------
    @property
    def internal_names(self) -> tuple[str, ...]:
        """Names of the internals row: :data:`RUNTIME_INTERNALS` then the law's."""
        return self._names

    @property
    def params(self) -> ControllerParams:
        """The law's parameters."""
        return self.law.params

    @property
    def active(self) -> bool:
        """Whether the controller is engaged (lifecycle active)."""
        return self.facts.active

    @property
    def safe(self) -> bool:
        """Whether the runtime is in the safe state."""
        return bool(self._safe_kind)

    @property
    def period(self) -> float:
        """Nominal control period, s."""
        return self._period

    # -- headless entry ---------------------------------------------------------------
    def control(self, state: VehicleState) -> ControlOutput:
        """Step the law on one new state (lockstep semantics) and return the output.

        The stamp is ``round(state.t * 1e9)`` ns and the receive time ``state.t``.
        A rejected state gives the safe (or held) output with the law not stepped.
        """
        stamp_ns = round(state.t * 1e9)
        cmd = self._arrive(stamp_ns, state, state.t, None, '', None, True)
        if cmd is not None and cmd.ref is not None and cmd.internals is not None:
            return ControlOutput(cmd.tau, cmd.ref, cmd.internals, False)
        if cmd is None:       # inactive (lifecycle): nothing commanded
            cmd = Command(0.0, stamp_ns, True, False, None)
        ref = self._peek_ref(state.t, state)
        row = cmd.internals
        if row is None:
            row = self._row(state.t, ref, cmd.tau, cmd.safe)
        else:
            ref = Reference(float(row[1]), float(row[2]), float(row[3]))
        return ControlOutput(cmd.tau, ref, row, cmd.safe)

    # -- event entry ------------------------------------------------------------------
    def on_state(self, stamp_ns: int, state: VehicleState | None, receive_time: float,
                 source_id: Hashable | None = None, error: str = '',
                 clock_ns: int | None = None) -> Command | None:
        """
        Take one received state; lockstep: return the command that answers it.

        Parameters
        ----------
        stamp_ns
            the message's header stamp, ns (any integer, negative included).
        state
            the converted state (``t`` = stamp in s), or None when the message did not
            convert; ``error`` then says why.
        receive_time
            arrival time on the caller's monotonic clock, s.
        source_id
            publisher id (e.g. the DDS publisher gid as bytes); None = unknown.
        clock_ns
            the caller's clock (ROS time) at arrival, ns, for the far-future check;
            None or 0 (no clock yet) skips it.

        Returns
        -------
        Command or None
            lockstep: the answer (stepped, safe zero or held), None for an ignored
            second publisher or while inactive. Free-running: always None (the next
            :meth:`on_tick` commands).

        """
        return self._arrive(stamp_ns, state, receive_time, source_id, error, clock_ns,
                            self.config.lockstep)

    def on_reference(self, z: float, receive_time: float) -> bool:
        """Take a depth set-point (m); a non-finite one is ignored and reported (False)."""
        try:
            self.reference.set_setpoint(float(z))
        except (TypeError, ValueError):
            self._setpoint_rejects += 1
            self._event('rejected_setpoint', receive_time)
            if self._throttle('setpoint', receive_time):
                self._log('warn', f'ignored non-finite depth set-point {z} '
                          f'({self._setpoint_rejects} so far)')
            return False
        return True

    def on_achieved_torque(self, tau: float | None) -> None:
        """Take the achieved pitch torque (N m, FRD; None or non-finite = unknown)."""
        self._tau_achieved = float(tau) if tau is not None and math.isfinite(tau) else None

    def on_tick(self, now: float, stamp_ns: int) -> Command | None:
        """
        Free-running control tick at ``now`` (monotonic s), command stamp ``stamp_ns``.

        Steps the law once on the latest accepted state if one arrived since the last
        step; otherwise holds the last command (zero in the safe state). Returns None in
        lockstep or while inactive.
        """
        if self.config.lockstep:
            return None
        self.ticks += 1
        if self._last_tick_ns is not None:
            gap = (stamp_ns - self._last_tick_ns) * 1e-9
            if gap > 2.5 * self._period:
                self._event('timer_starvation', now)
                if self._throttle('starvation', now):
                    self._log('warn', f'control tick {gap:.3f} s after the last (period '
                              f'{self._period:.3f} s)')
            self.max_tick_gap = max(self.max_tick_gap, gap)
        self._last_tick_ns = stamp_ns
        self.facts.last_tick = now
        self.facts.untick_since = None
        self.check(now)
        if not self.active:
            return None
        pending = self._pending
        if self._safe_kind:
            return self._safe_command(stamp_ns, stamp_ns * 1e-9, None)
        if pending is None:
            return Command(self._tau, stamp_ns, False, False, None)
        self._pending = None
        return self._step_command(pending[0], pending[1], stamp_ns, now)

    def check(self, now: float) -> None:
        """Enter the safe state if no state was accepted within ``state_timeout``."""
        last = self.facts.last_accept
        if (last is not None and not self._safe_kind
                and now - last > self.config.state_timeout):
            self._pending = None
            self._enter_safe('stale', f'no accepted state for {now - last:.3f} s '
                             f'(state_timeout {self.config.state_timeout:g} s)', now)

    def note_publishers(self, count: int, now: float) -> None:
        """Tell how many publishers the state topic has (graph); more than one is reported."""
        if count > 1:
            self._event('second_publisher', now)
            if self._throttle('publishers', now):
                self._log('warn', f'{count} publishers on the state topic')
        self.publishers = count
        self.supervisor.publishers = count

    def set_clock_ok(self, ok: bool) -> None:
        """Tell whether the caller's clock runs (False: ``use_sim_time`` and no /clock)."""
        self.facts.clock_ok = bool(ok)

    # -- lifecycle --------------------------------------------------------------------
    def activate(self) -> None:
        """
        Engage (lifecycle activate).

        Topic mode: the reference restarts at the current depth (bumpless); sinusoid
        mode follows the paper's fixed ``z_d(t)`` (no restart: the trajectory is a
        function of time). The law per ``estimates_on_activate`` (reset, or keep: its
        filters tracked the state while inactive).
        """
        if self.active:
            return
        self.facts.active = True
        self.reference.restart()
        self._pending = None
        if self.config.estimates_on_activate == 'reset':
            self._restart_law('reset')
        ref = ('set-points from the current depth' if self.reference.mode == 'topic'
               else 'the sinusoid z_d(t)')
        self._log('info', f'activated: control engaged (reference: {ref}, estimates '
                  f'{self.config.estimates_on_activate})')

    def deactivate(self, stamp_ns: int) -> Command:
        """Disengage; return the neutral command (zero torque) to publish once."""
        self.facts.active = False
        self._pending = None
        self._tau = 0.0
        self._log('info', 'deactivated: neutral command sent, commanding stopped')
        return Command(0.0, stamp_ns, True, False, None)

    # -- parameters -------------------------------------------------------------------
    def configure(self, config: RuntimeConfig) -> None:
        """Apply new runtime parameters live (``lockstep`` is read-only).

        A reference mode switch to 'topic' restarts the prefilter at the current depth;
        a new prefilter bandwidth keeps the filter state; bounds apply to the next state.
        """
        if config.lockstep != self.config.lockstep:
            msg = f'lockstep is read-only on a running controller (is {self.config.lockstep})'
            raise ParameterError(msg)
        self._dt_max = self._check_period(config)
        self.config = config
        self._period = config.period
        self._check_achieved = config.use_achieved_torque
        ref = self.reference
        ref.stage.config = config.stage
        self._stage_params = None
        ref.set_mode(config.reference_mode)
        ref.sinusoid = SinusoidReference(config.reference_mean, config.reference_amplitude,
                                         config.reference_omega)
        ref.set_prefilter_omega(config.prefilter_omega)
        self.supervisor.config = config.supervisor

    def _sync_stage(self) -> None:
        """Give the governor the law's pitch and rate limits (``governor.limits: law``)."""
        params = self.law.params
        self._stage_params = params
        cfg = self.config.stage
        if self.config.governor_limits == 'law':
            values = params.values
            th = float(values.get('theta_max', cfg.theta_max))
            qm = float(values.get('q_max', cfg.q_max))
            if (th, qm) != (cfg.theta_max, cfg.q_max):
                cfg = replace(cfg, theta_max=th, q_max=qm)
        self.reference.stage.config = cfg

    def _check_period(self, config: RuntimeConfig) -> float:
        """Return the longest step dt; ParameterError if the rate is too slow for the law."""
        limit = getattr(self.law, 'max_period', math.inf)
        if config.period > limit * (1.0 + 1e-9):
            msg = (f'rate_hz {config.rate_hz:g} Hz is too slow for law '
                   f'{self.law.params.law!r}: its control period must be <= {limit:.3g} s '
                   f'(rate_hz >= {1.0 / limit:.3g} Hz)')
            raise ParameterError(msg)
        return min(_DT_MAX * config.period, limit)

    # -- health -----------------------------------------------------------------------
    def poll_health(self, now: float) -> bool:
        """Return True when the status (level, reason, message) changed since the last poll.

        The most severe status seen since the last :meth:`health` is kept for it, so a
        fault shorter than the caller's publishing interval is still reported once.
        """
        key = self._status(now)
        if key == self._health_key:
            return False
        self._health_key = key
        if self._latched is None or key[0] >= self._latched[0]:
            self._latched = key
        return True

    def health(self, now: float) -> HealthReport:
        """Return the full status with key/values (see :mod:`auv_dive_control.health`).

        The status is the most severe one since the last call (see :meth:`poll_health`),
        else the current one.
        """
        current = self._status(now)
        latched = self._latched
        self._latched = None
        level, reason, message = latched if latched is not None and (
            latched[0] > current[0]) else current
        if (level, reason, message) != current:
            self._health_key = None          # the current status is a change again
        f = self.facts
        age = (now - f.last_accept) if f.last_accept is not None else math.inf
        values = {
            'law': self.law.params.law,
            'mode': 'lockstep' if self.config.lockstep else 'free-running',
            'active': str(self.active), 'reference': self.reference.mode,
            'setpoint': str(self.reference.setpoint), 'steps': str(self.steps),
            'states': str(f.received), 'state_age': f'{age:.3f}',
            'state_rate': f'{self.state_rate:.1f}', 'safe': str(self.safe),
            'frozen': str(self._frozen), 'restarts': str(self.restarts),
            'coalesced': str(self.coalesced),
            'rejected': str(sum(n for k, n in self.counts.items()
                                if k not in ('accepted', 'first'))),
            'fault': self._safe_detail,
            'max_tick_gap': f'{self.max_tick_gap:.3f}',
            'rejected_setpoints': str(self._setpoint_rejects),
            'publishers': str(self.publishers),
        }
        values.update({f'count.{k}': str(n) for k, n in sorted(self.counts.items())})
        return HealthReport(level, reason, message, values)

    def _status(self, now: float) -> tuple[int, str, str]:
        self.check(now)
        return evaluate(self.facts, now, self._period, self.config.state_timeout,
                        self.config.warn_hold)

    def _event(self, reason: str, now: float) -> None:
        self.facts.events[reason] = now

    # -- internals --------------------------------------------------------------------
    def _arrive(self, stamp_ns: int, state: VehicleState | None, receive_time: float,
                source_id: Hashable | None, error: str, clock_ns: int | None,
                lockstep: bool) -> Command | None:
        f = self.facts
        f.received += 1
        self._count_rate(stamp_ns, receive_time, lockstep)
        v = self.supervisor.check(stamp_ns, state, receive_time, source_id, error, clock_ns)
        kind = v.kind
        counts = self.counts
        counts[kind] = counts.get(kind, 0) + 1
        if kind not in ACCEPTED_KINDS:
            return self._reject(v, stamp_ns, receive_time, lockstep)
        assert state is not None
        f.last_accept = receive_time
        if f.untick_since is None:
            f.untick_since = receive_time
        if kind != 'accepted':
            if kind in NEW_EPISODE_KINDS:
                self._begin_episode(v, receive_time)
            elif kind == 'adopted_jump':
                self._log('warn', f'{KIND_TEXT[kind]}: {v.detail}')
        if self._safe_kind:
            self._leave_safe(receive_time)
        if not f.active:
            if self.config.estimates_on_activate == 'keep':
                self._track(stamp_ns, state)
            return None
        if lockstep:
            return self._step_command(stamp_ns, state, stamp_ns, receive_time)
        if self._pending is not None:
            self.coalesced += 1
        self._pending = (stamp_ns, state)
        return None

    def _reject(self, v: Verdict, stamp_ns: int, now: float,
                lockstep: bool) -> Command | None:
        kind = v.kind
        if kind in HOLD_KINDS:
            reason = 'repeated' if kind == 'repeated' else 'second_publisher'
            self._event(reason, now)
            if self._throttle(kind, now):
                self._log('warn', f'{KIND_TEXT[kind]}: {v.detail}')
            if kind == 'second_publisher' or not self.active or not lockstep:
                return None
            return Command(self._tau, stamp_ns, bool(self._safe_kind), False, None)
        self._pending = None
        self._enter_safe(kind, v.detail, now)
        if not lockstep or not self.active:
            return None
        return self._safe_command(stamp_ns, stamp_ns * 1e-9, None)

    def _begin_episode(self, v: Verdict, now: float) -> None:
        self.restarts += 1
        self._event('restarted', now)
        self.reference.restart()
        self._pending = None
        self._restart_law(self.config.estimates_on_restart)
        self._log('warn', f'{KIND_TEXT[v.kind]}{": " + v.detail if v.detail else ""}; '
                  f'reference restarted at the current depth, estimates '
                  f'{self.config.estimates_on_restart}')

    def _restart_law(self, policy: str) -> None:
        """
        Start a new episode for the law.

        'reset' restarts everything; 'keep' keeps the estimates (a law's optional
        ``restart()`` re-initialises its filters; without it they continue).
        """
        if policy == 'reset':
            self.law.reset()
        else:
            restart = getattr(self.law, 'restart', None)
            if callable(restart):
                restart()
        self._new_episode = True

    def _enter_safe(self, kind: str, detail: str, now: float) -> None:
        self.counts.setdefault(kind, 0)
        if self._safe_kind != kind:
            if self._throttle('safe:' + kind, now):
                self._log('error', f'safe state (zero torque, adaptation frozen): '
                          f'{_SAFE_TEXT[kind]}: {detail}')
            self._safe_kind = kind
            self._safe_detail = detail
            self.facts.safe_text = _SAFE_TEXT[kind]
        self._tau = 0.0
        self._freeze(True)

    def _leave_safe(self, now: float) -> None:
        was = _SAFE_TEXT[self._safe_kind]
        self._safe_kind = ''
        self._safe_detail = ''
        self.facts.safe_text = ''
        if self._throttle('recovered', now):
            self._log('info', f'good state again; control resumed (was: {was})')

    def _freeze(self, frozen: bool) -> None:
        if frozen != self._frozen:
            self.law.freeze(frozen)
            self._frozen = frozen

    def _count_rate(self, stamp_ns: int, receive_time: float, lockstep: bool) -> None:
        """States per second (lockstep: of stamp time; free-running: of receive time)."""
        t = stamp_ns * 1e-9 if lockstep else receive_time
        t0 = self._rate_t0
        if t0 is None or t < t0:
            self._rate_t0, self._rate_n = t, 0
            return
        self._rate_n += 1
        if t - t0 >= 1.0:
            self.state_rate = self._rate_n / (t - t0)
            self._rate_t0, self._rate_n = t, 0
            if self.state_rate > self.config.flood_ratio * self.config.rate_hz:
                self._event('flood', receive_time)
                if self._throttle('flood', receive_time):
                    self._log('warn', f'state flood: {self.state_rate:.0f} states/s for '
                              f'a {self.config.rate_hz:g} Hz controller'
                              + ('' if lockstep else ' (coalesced: the latest wins)'))

    def _dt(self, stamp_ns: int) -> float:
        """Step dt (s) for a state stamped ``stamp_ns``; remembers it as the last step."""
        last, self._last_step_ns = self._last_step_ns, stamp_ns
        p = self._period
        if last is None or self._new_episode:
            self._new_episode = False
            return p
        return min(max((stamp_ns - last) * 1e-9, _DT_MIN * p), self._dt_max)

    def _law_state(self, state: VehicleState) -> VehicleState:
        if not self.config.use_achieved_torque:
            return state if state.tau_achieved is None else state._replace(tau_achieved=None)
        if state.tau_achieved is None and self._tau_achieved is not None:
            return state._replace(tau_achieved=self._tau_achieved)
        return state

    def _step_command(self, state_ns: int, state: VehicleState, stamp_ns: int,
                      now: float) -> Command:
        """Step the law on ``state`` and build the command stamped ``stamp_ns``."""
        if self._frozen:
            self._freeze(False)
        last, self._last_step_ns = self._last_step_ns, state_ns
        p = self._period
        if last is None or self._new_episode:
            self._new_episode = False
            dt = p
        else:
            dt = min(max((state_ns - last) * 1e-9, _DT_MIN * p), self._dt_max)
        t = state.t
        reference = self.reference
        eta = state.eta
        raw = (reference.sinusoid(t) if reference.mode == 'sinusoid' and
               reference.function is None else reference.at(t, float(eta[2]), dt))
        if self.law.params is not self._stage_params:
            self._sync_stage()
        shaped: ShapedReference = reference.shape(raw, float(eta[2]), float(state.z_dot),
                                                  float(state.nu[0]), dt)
        # tuple.__new__: the NamedTuples without their Python-level __new__ (every step)
        ref: Reference = tuple.__new__(Reference, (shaped.z_d, shaped.z_d_dot,
                                                   shaped.z_d_ddot))
        law = self.law
        tau = law.step(self._law_state(state) if self._check_achieved or
                       state.tau_achieved is not None else state, shaped, dt)
        row = np.empty(self._n_row)
        row[:6] = (t, ref.z_d, ref.z_d_dot, ref.z_d_ddot, tau, 0.0)
        row[6:] = law.internals()
        if self._infeasible >= 0 and row[self._infeasible] > 0.5:
            self._event('infeasible_reference', now)    # a WARN while it lasts (warn_hold)
        if not math.isfinite(row.dot(row)):      # NaN, Inf (or |x| > 1e154: a runaway)
            law.reset()
            self._new_episode = True
            self._enter_safe('law_fault', f'tau = {tau} at t = {t:.3f} s', t)
            self.counts['law_fault'] = self.counts.get('law_fault', 0) + 1
            return self._safe_command(stamp_ns, t, None)
        self.steps += 1
        self._tau = tau
        self._last_ref = ref
        out: Command = tuple.__new__(Command, (tau, stamp_ns, False, True, row, ref))
        return out

    def _track(self, stamp_ns: int, state: VehicleState) -> None:
        """Inactive with kept estimates: step the law frozen so its filters stay current."""
        self._freeze(True)
        dt = self._dt(stamp_ns)
        z = float(state.eta[2])
        ref = (self.reference.sinusoid(state.t) if self.reference.mode == 'sinusoid'
               and self.reference.function is None else Reference(z, 0.0, 0.0))
        tau = self.law.step(self._law_state(state), ref, dt)
        if not math.isfinite(tau + sum(self.law.internals().tolist())):
            self.law.reset()
            self._new_episode = True

    def _safe_command(self, stamp_ns: int, t: float, state: VehicleState | None) -> Command:
        self._tau = 0.0
        return Command(0.0, stamp_ns, True, False,
                       self._row(t, self._peek_ref(t, state), 0.0, True))

    def _peek_ref(self, t: float, state: VehicleState | None) -> Reference:
        if self._last_ref is not None and self.reference.mode == 'topic':
            return self._last_ref
        z = float(state.eta[2]) if state is not None else (
            self._last_ref.z_d if self._last_ref is not None else math.nan)
        return self.reference.peek(t, z)

    def _row(self, t: float, ref: Reference, tau: float, safe: bool) -> np.ndarray:
        row = np.empty(self._n_row)
        row[:6] = (t, ref.z_d, ref.z_d_dot, ref.z_d_ddot, tau, 1.0 if safe else 0.0)
        row[6:] = self.law.internals()
        return row
