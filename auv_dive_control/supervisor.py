"""
State supervisor: which incoming vehicle states may enter the law (pure, no clock of its own).

Every state the runtime receives is classified here, in this order (the first case that
applies wins):

============================  ================================================================
case (``Verdict.kind``)       when
============================  ================================================================
``second_publisher``          the state comes from another source (publisher id) than the
                              current one while the current one is alive
``unreadable``                it did not convert (NaN/Inf, unknown frame; text from caller)
``negative_stamp``            stamp < 0
``implausible``               a value outside :class:`SupervisorConfig`'s bounds
``future``                    stamp ahead of the caller's clock by > ``future_tolerance``
``zero_stamp``                stamp == 0 (unset) while the caller's clock is past
                              ``restart_threshold`` (without a clock, 0 is a stamp like any)
``source_switch`` (accepted)  a new source after the current one fell silent: new episode
``first`` (accepted)          the first state of the runtime or after a reset
``repeated``                  stamp equal to the last accepted one
``restart`` (accepted)        stamp back by more than ``restart_threshold``: new episode
``backwards``                 stamp back by less than that
``stamp_jump``                stamp ahead of the last accepted by > ``stamp_jump_max``
``jump``                      depth or attitude moved more than the bounds allow since the
                              last accepted state
``accepted``                  none of the above
============================  ================================================================

Without source ids (the EventsExecutor has no MessageInfo) but with more than one
publisher on the topic (:attr:`StateSupervisor.publishers`, from the graph), a state that
does not continue the episode of the current publisher while that one is alive (within
``source_timeout``) is ``second_publisher`` too: ignored, never a restart or a jump.

A ``stamp_jump`` or ``jump`` state opens a candidate track; ``confirm_states`` consecutive
states that agree with each other (and not with the last accepted one) are adopted:
``adopted_jump`` (a navigation-filter correction: the new level, same episode) or
``adopted_stamp_jump`` (the source's clock jumped: new episode). One glitch is rejected
and the next good state continues the episode.

Times: stamps in integer nanoseconds; ``receive_time`` in seconds on the caller's
monotonic clock (steady clock in the node, log or simulated time in replay).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Hashable, NamedTuple

from auv_dive_control.errors import ParameterError
from auv_dive_control.state import VehicleState

__all__ = ['SupervisorConfig', 'StateSupervisor', 'Verdict', 'SequenceTracker',
           'ACCEPTED_KINDS',
           'NEW_EPISODE_KINDS', 'SAFE_KINDS', 'HOLD_KINDS', 'KIND_TEXT']

_NS = 1_000_000_000
_INF = math.inf

#: verdicts whose state enters the law
ACCEPTED_KINDS = frozenset({'accepted', 'first', 'restart', 'source_switch', 'adopted_jump',
                            'adopted_stamp_jump'})
#: accepted verdicts that start a new episode (reference and filters restart)
NEW_EPISODE_KINDS = frozenset({'restart', 'source_switch', 'adopted_stamp_jump'})
#: rejected verdicts answered with the safe state (zero torque, adaptation frozen)
SAFE_KINDS = frozenset({'unreadable', 'negative_stamp', 'implausible', 'future',
                        'zero_stamp', 'backwards', 'stamp_jump', 'jump'})
#: rejected verdicts that change nothing (the last command is held)
HOLD_KINDS = frozenset({'repeated', 'second_publisher'})

#: one stable line per case (diagnostics and logs; details go to key/values)
KIND_TEXT = {
    'accepted': 'state accepted', 'first': 'first state',
    'restart': 'source restarted (stamps went back): new episode',
    'source_switch': 'state source changed: new episode',
    'adopted_jump': 'state jump confirmed: new level accepted',
    'adopted_stamp_jump': 'stamp jump confirmed: new episode',
    'unreadable': 'unreadable state', 'negative_stamp': 'negative stamp',
    'implausible': 'implausible state', 'future': 'stamp ahead of the clock',
    'zero_stamp': 'zero (unset) stamp', 'repeated': 'repeated stamp',
    'backwards': 'stamp went backwards', 'stamp_jump': 'stamp jumped ahead',
    'jump': 'state jumped', 'second_publisher': 'second publisher on the state topic',
}


@dataclass(frozen=True)
class SupervisorConfig:
    """
    Plausibility bounds and thresholds (defaults fit a REMUS 100 class AUV).

    Attributes
    ----------
    depth_min, depth_max
        accepted depth range, m (NED z, + down).
    position_max
        bound on |x|, |y|, m.
    speed_max
        bound on |u|, |v|, |w| and |z_dot|, m/s.
    rate_max
        bound on |p|, |q|, |r|, rad/s.
    roll_max, pitch_max
        bounds on |phi|, |theta|, rad.
    jump_depth
        depth change allowed between consecutive states beyond ``speed_max * dt``, m.
    jump_angle
        roll/pitch change allowed beyond ``rate_max * dt``, rad.
    confirm_states
        consecutive consistent states that confirm a jump (new level or clock).
    restart_threshold
        stamps going back by more than this start a new episode, s.
    future_tolerance
        a stamp this far ahead of the caller's clock is rejected, s.
    stamp_jump_max
        a stamp this far ahead of the last accepted one needs confirmation, s.
    source_timeout
        another source takes over after the current one was silent this long, s.

    """

    depth_min: float = -10.0
    depth_max: float = 1000.0
    position_max: float = 1.0e7
    speed_max: float = 10.0
    rate_max: float = 3.0
    roll_max: float = 1.2
    pitch_max: float = 1.2
    jump_depth: float = 1.0
    jump_angle: float = 0.2
    confirm_states: int = 5
    restart_threshold: float = 1.0
    future_tolerance: float = 2.0
    stamp_jump_max: float = 10.0
    source_timeout: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                msg = f'supervisor.{f.name} must be a finite number, got {v!r}'
                raise ParameterError(msg)
        if self.depth_min >= self.depth_max:
            msg = (f'supervisor.depth_min ({self.depth_min}) must be < depth_max '
                   f'({self.depth_max})')
            raise ParameterError(msg)
        for name in ('position_max', 'speed_max', 'rate_max', 'roll_max', 'pitch_max',
                     'restart_threshold', 'stamp_jump_max'):
            if getattr(self, name) <= 0.0:
                msg = f'supervisor.{name} must be > 0, got {getattr(self, name)}'
                raise ParameterError(msg)
        for name in ('jump_depth', 'jump_angle', 'future_tolerance', 'source_timeout'):
            if getattr(self, name) < 0.0:
                msg = f'supervisor.{name} must be >= 0, got {getattr(self, name)}'
                raise ParameterError(msg)
        if int(self.confirm_states) != self.confirm_states or self.confirm_states < 1:
            msg = f'supervisor.confirm_states must be an integer >= 1, got {self.confirm_states}'
            raise ParameterError(msg)

    def replace(self, **changes: Any) -> SupervisorConfig:
        """Return a copy with some fields changed (validated)."""
        return replace(self, **changes)


class Verdict(NamedTuple):
    """What to do with one state: ``kind`` (see the module table) and a detail line."""

    kind: str
    detail: str = ''

    @property
    def accepted(self) -> bool:
        """Whether the state enters the law."""
        return self.kind in ACCEPTED_KINDS

    @property
    def new_episode(self) -> bool:
        """Whether the state starts a new episode (bumpless restart)."""
        return self.kind in NEW_EPISODE_KINDS


_ACCEPTED = Verdict('accepted')


class _Anchor(NamedTuple):
    stamp_ns: int
    z: float
    phi: float
    theta: float


class StateSupervisor:
    """
    Classify incoming states against the bounds and the last accepted state.

    ``check`` updates the supervisor's memory (last accepted state, source, candidate);
    it never raises for any input.
    """

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.config = config or SupervisorConfig()
        #: publishers of the state topic (graph); > 1 without source ids: see the module doc
        self.publishers = 1
        self.reset()

    @property
    def config(self) -> SupervisorConfig:
        """The bounds and thresholds (settable: applies from the next state)."""
        return self._config

    @config.setter
    def config(self, config: SupervisorConfig) -> None:
        self._config = config
        self._restart_ns = config.restart_threshold * _NS
        self._future_ns = config.future_tolerance * _NS
        self._stamp_jump_ns = config.stamp_jump_max * _NS
        self._box = (config.depth_min, config.depth_max, config.position_max,
                     config.speed_max, config.rate_max, config.roll_max, config.pitch_max)

    def reset(self) -> None:
        """Forget the episode and the source (the next plausible state is ``first``)."""
        self._last: _Anchor | None = None
        self._last_rx = -math.inf
        self._primary: Hashable | None = None
        self._primary_rx = -math.inf
        self._cand: _Anchor | None = None
        self._cand_kind = ''
        self._cand_n = 0

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the last accepted state (None before the first)."""
        return None if self._last is None else self._last.stamp_ns

    @property
    def source(self) -> Hashable | None:
        """Return the current source id (None if unknown)."""
        return self._primary

    def check(self, stamp_ns: int, state: VehicleState | None, receive_time: float,
              source_id: Hashable | None = None, error: str = '',
              clock_ns: int | None = None) -> Verdict:
        """
        Classify one state and remember it if accepted.

        Parameters
        ----------
        stamp_ns
            header stamp, ns.
        state
            the converted state, or None when it did not convert (``error`` says why).
        receive_time
            caller's monotonic time of arrival, s.
        source_id
            publisher id (hashable; None = unknown, all states count as one source).
        error
            why the state did not convert.
        clock_ns
            the caller's clock at arrival (ns); None or <= 0 skips the future check.

        """
        cfg = self._config
        switch = False
        if source_id is not None:
            if self._primary is None:
                self._primary = source_id
            elif source_id != self._primary:
                if receive_time - self._primary_rx <= cfg.source_timeout:
                    return Verdict('second_publisher',
                                   f'states from {_short(source_id)} while '
                                   f'{_short(self._primary)} publishes')
                self._primary = source_id
                switch = True
            self._primary_rx = receive_time
        if state is None:
            return Verdict('unreadable', error or 'state did not convert')
        if stamp_ns < 0:
            return Verdict('negative_stamp', f'stamp {stamp_ns * 1e-9:.9f} s < 0')
        bad = self._implausible(state)
        if bad:
            return Verdict('implausible', bad)
        if clock_ns is not None and clock_ns > 0 and stamp_ns - clock_ns > self._future_ns:
            return Verdict('future', f'stamp {(stamp_ns - clock_ns) * 1e-9:.3f} s ahead of '
                           f'the clock (tolerance {cfg.future_tolerance:g} s)')
        eta = state.eta
        # tuple.__new__: the NamedTuple without its Python-level __new__ (every state)
        now: _Anchor = tuple.__new__(_Anchor, (stamp_ns, float(eta[2]), float(eta[3]),
                                               float(eta[4])))
        last = self._last
        if stamp_ns == 0 and clock_ns is not None and clock_ns > self._restart_ns:
            return Verdict('zero_stamp', f'stamp 0 (unset) with the clock at '
                           f'{clock_ns * 1e-9:.3f} s')
        if switch or last is None:
            self._accept(now, receive_time)
            return Verdict('source_switch' if switch and last is not None else 'first')
        d = stamp_ns - last.stamp_ns
        if d == 0:
            return Verdict('repeated', f'stamp {stamp_ns * 1e-9:.9f} s again')
        # Several publishers, no ids, the current one alive: a state that does not continue
        # its episode is the other publisher's (ignored), never a restart or a jump.
        other = (source_id is None and self.publishers > 1
                 and receive_time - self._last_rx <= cfg.source_timeout)
        if d < 0:
            if other:
                return self._other(f'stamp {-d * 1e-9:.3f} s before the last accepted')
            if -d > self._restart_ns:
                self._accept(now, receive_time)
                return Verdict('restart', f'stamps went back {-d * 1e-9:.3f} s')
            return Verdict('backwards', f'stamp {-d * 1e-9:.9f} s before the last accepted')
        if d > self._stamp_jump_ns:
            if other:
                return self._other(f'stamp {d * 1e-9:.3f} s after the last accepted')
            return self._candidate('stamp_jump', now,
                                   f'stamp {d * 1e-9:.3f} s after the last accepted (max '
                                   f'{cfg.stamp_jump_max:g} s)', receive_time)
        jump = self._jump(now, last)
        if jump:
            if other:
                return self._other(jump)
            return self._candidate('jump', now, jump, receive_time)
        self._accept(now, receive_time)
        return _ACCEPTED

    def _other(self, detail: str) -> Verdict:
        return Verdict('second_publisher', f'{detail} ({self.publishers} publishers)')

    # -- helpers ----------------------------------------------------------------------
    def _accept(self, a: _Anchor, receive_time: float) -> None:
        self._last = a
        self._last_rx = receive_time
        self._cand = None
        self._cand_n = 0

    def _candidate(self, kind: str, a: _Anchor, detail: str, receive_time: float) -> Verdict:
        """Reject ``a`` unless it confirms the open candidate track."""
        cand = self._cand
        if (cand is not None and self._cand_kind == kind and a.stamp_ns > cand.stamp_ns
                and a.stamp_ns - cand.stamp_ns <= self._stamp_jump_ns
                and not self._jump(a, cand)):
            self._cand_n += 1
        else:
            self._cand_kind = kind
            self._cand_n = 1
        self._cand = a
        if self._cand_n >= self.config.confirm_states:
            self._accept(a, receive_time)
            return Verdict(f'adopted_{kind}', detail)
        return Verdict(kind, detail)

    def _jump(self, a: _Anchor, ref: _Anchor) -> str:
        cfg = self._config
        dt = max(a.stamp_ns - ref.stamp_ns, 0) * 1e-9
        dz = abs(a.z - ref.z)
        if dz > cfg.jump_depth + cfg.speed_max * dt:
            return (f'depth moved {dz:.3g} m in {dt:.3f} s (max {cfg.jump_depth:g} m + '
                    f'{cfg.speed_max:g} m/s)')
        lim = cfg.jump_angle + cfg.rate_max * dt
        if abs(a.theta - ref.theta) > lim or abs(a.phi - ref.phi) > lim:
            name, x, y = (('pitch', a.theta, ref.theta) if abs(a.theta - ref.theta) > lim
                          else ('roll', a.phi, ref.phi))
            return f'{name} moved {abs(x - y):.3g} rad in {dt:.3f} s (max {lim:.3g} rad)'
        return ''

    def _implausible(self, s: VehicleState) -> str:
        """Return why the state is outside the bounds ('' if it is not)."""
        eta, nu = s.eta, s.nu
        if len(eta) == 6 and len(nu) == 6:       # the common case in one expression
            x, y, z, phi, theta, psi = eta.tolist()
            u, v, w, p, q, r = nu.tolist()
            zd = s.z_dot
            z0, z1, pm, sm, rm, ro, pt = self._box
            # any NaN or Inf fails a comparison and goes to the detailed checks below
            if (z0 <= z <= z1 and -pm <= x <= pm and -pm <= y <= pm and -sm <= u <= sm
                    and -sm <= v <= sm and -sm <= w <= sm and -sm <= zd <= sm
                    and -rm <= p <= rm and -rm <= q <= rm and -rm <= r <= rm
                    and -ro <= phi <= ro and -pt <= theta <= pt and -_INF < psi < _INF):
                return ''
        return self._why_implausible(s)

    def _why_implausible(self, s: VehicleState) -> str:
        cfg = self._config
        eta, nu = s.eta, s.nu
        if len(eta) != 6 or len(nu) != 6:
            return f'malformed state: eta {list(eta)}, nu {list(nu)}'
        x, y, z, phi, theta, _ = eta.tolist()
        u, v, w, p, q, r = nu.tolist()
        z_dot = float(s.z_dot)
        if not math.isfinite(x + y + z + phi + theta + u + v + w + p + q + r + z_dot + _):
            if not all(math.isfinite(c) for c in (x, y, z, phi, theta, _, u, v, w, p, q, r,
                                                  z_dot)):
                return f'non-finite state: eta {eta.tolist()}, nu {nu.tolist()}, z_dot {z_dot}'
        if not cfg.depth_min <= z <= cfg.depth_max:
            return f'depth {z:.6g} m outside [{cfg.depth_min:g}, {cfg.depth_max:g}] m'
        pm = cfg.position_max
        if not (-pm <= x <= pm and -pm <= y <= pm):
            return f'position ({x:.6g}, {y:.6g}) m beyond {pm:g} m'
        sm = cfg.speed_max
        if not (-sm <= u <= sm and -sm <= v <= sm and -sm <= w <= sm and -sm <= z_dot <= sm):
            name, val = max(zip(('u', 'v', 'w', 'z_dot'), (u, v, w, z_dot)),
                            key=lambda c: abs(c[1]))
            return f'speed {name} = {val:.6g} m/s beyond {sm:g} m/s'
        rm = cfg.rate_max
        if not (-rm <= p <= rm and -rm <= q <= rm and -rm <= r <= rm):
            name, val = max(zip(('p', 'q', 'r'), (p, q, r)), key=lambda c: abs(c[1]))
            return f'rate {name} = {val:.6g} rad/s beyond {rm:g} rad/s'
        if not -cfg.roll_max <= phi <= cfg.roll_max:
            return f'roll {phi:.6g} rad beyond {cfg.roll_max:g} rad'
        if not -cfg.pitch_max <= theta <= cfg.pitch_max:
            return f'pitch {theta:.6g} rad beyond {cfg.pitch_max:g} rad'
        if not math.isfinite(_):
            return f'yaw {_} not finite'
        return ''


def _short(source: Hashable) -> str:
    if isinstance(source, (bytes, bytearray)):
        return source.hex()[:12]
    text = str(source)
    return text if len(text) <= 24 else text[:24] + '...'


class _Track(NamedTuple):
    source: int
    last_seq: int
    last_rx: float


class SequenceTracker:
    """
    Tell DDS writers of one topic apart by their publication sequence numbers.

    rclpy's MessageInfo on Jazzy has no publisher gid, only ``publication_sequence_number``
    (1, 2, 3, ... per writer). A message continues the track of a writer when its number
    is above that writer's last by at most ``1 + max_rate * (seconds since it)`` (lost or
    overwritten samples allowed; a writer never publishes faster than ``max_rate``);
    the closest such track wins, otherwise it opens a new track (a new writer, or a
    restarted one: numbers start again at 1). Tracks silent for ``forget`` seconds are
    dropped. Limitation: two writers whose numbers advance in step within each other's
    window can be confused; the graph's publisher count still reports them.
    """

    def __init__(self, max_rate: float = 1.0e5, forget: float = 10.0) -> None:
        self.max_rate = float(max_rate)
        self.forget = float(forget)
        self._tracks: list[_Track] = []
        self._next = 1

    def track(self, seq: int | None, now: float) -> int | None:
        """Return the source id (int) of a message numbered ``seq`` arriving at ``now``."""
        if seq is None or seq <= 0:
            return None
        best = -1
        best_gap = 0
        tracks = self._tracks
        for i, tr in enumerate(tracks):
            gap = seq - tr.last_seq
            if 0 < gap <= 1 + self.max_rate * max(now - tr.last_rx, 0.0) and (
                    best < 0 or gap < best_gap):
                best, best_gap = i, gap
        if best >= 0:
            source = tracks[best].source
            tracks[best] = _Track(source, seq, now)
            return source
        self._tracks = [tr for tr in tracks if now - tr.last_rx <= self.forget]
        source = self._next
        self._next += 1
        self._tracks.append(_Track(source, seq, now))
        return source
