"""
Controller health: one status (level, reason, stable message, key/values), a log throttle.

Pure; times are the caller's monotonic seconds.

Reasons, most severe first (the first that applies is reported):

=====================  =======  ==========================================================
reason                 level    when
=====================  =======  ==========================================================
``inactive``           WARN     lifecycle inactive (disengaged): nothing is commanded
``no_clock``           ERROR    the caller reports no clock (``use_sim_time``, no /clock)
``no_state``           WARN     no state received yet
``safe``               ERROR    safe state (zero torque, adaptation frozen): the message
                                names the case (stale state, implausible state, ...)
``not_stepping``       ERROR    free-running: states have kept arriving for
                                ``max(5 periods, 0.5 s)`` without a control tick (a
                                stall of the whole source, states and sim time alike,
                                is not this: the first state after it starts the count)
``second_publisher``   WARN     another source publishes states (ignored); ``warn_hold``
``flood``              WARN     states arrive faster than ``flood_ratio`` x the rate
                                (coalesced: the latest wins)
``timer_starvation``   WARN     a control tick came more than 2.5 periods after the last
``restarted``          WARN     a new episode began (source restart or switch)
``repeated``           WARN     repeated stamps (held)
``rejected_setpoint``  WARN     a non-finite depth set-point was ignored
``infeasible_reference`` WARN   the law reports the reference unflyable (the governor had
                                to move it, or the loop is limited with a large error)
``ok``                 OK       the law steps on fresh states and commands go out
=====================  =======  ==========================================================

Event-like WARN reasons stay for ``warn_hold`` seconds after their last occurrence, so one
burst is one change in and one change out. Messages never hold a stamp or a count (those
are key/values), so the status changes only when the situation does.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, NamedTuple

__all__ = ['OK', 'WARN', 'ERROR', 'HealthReport', 'HealthFacts', 'evaluate',
           'DiagnosticsGate', 'Throttle', 'WARN_REASONS', 'REASON_TEXT']

OK, WARN, ERROR = 0, 1, 2

#: event-like WARN reasons, in reporting order, and their stable text
WARN_REASONS = ('second_publisher', 'flood', 'timer_starvation', 'restarted', 'repeated',
                'rejected_setpoint', 'infeasible_reference')
REASON_TEXT = {
    'inactive': 'inactive: not commanding (lifecycle)',
    'no_clock': 'no clock: use_sim_time is set and no /clock arrives',
    'no_state': 'no state received yet',
    'not_stepping': 'not stepping: fresh states but no control tick',
    'second_publisher': 'second publisher on the state topic: its states are ignored',
    'flood': 'state flood: states coalesced to the control rate',
    'timer_starvation': 'timer starvation: control tick late',
    'restarted': 'state source restarted: new episode',
    'repeated': 'repeated state stamps: command held',
    'rejected_setpoint': 'non-finite depth set-point ignored',
    'infeasible_reference': 'reference infeasible: the vehicle cannot fly it (shaped, or the '
                            'loop is limited)',
    'ok': 'controlling',
}


class HealthReport(NamedTuple):
    """One health status: level (0 OK, 1 WARN, 2 ERROR), reason code, message, key/values."""

    level: int
    reason: str
    message: str
    values: Mapping[str, str]


@dataclass
class HealthFacts:
    """What the runtime knows about itself (updated by the runtime, read by :func:`evaluate`)."""

    active: bool = True
    lockstep: bool = True
    clock_ok: bool = True
    received: int = 0
    safe_text: str = ''              # '' when not in the safe state
    last_tick: float | None = None   # monotonic time of the last control tick
    untick_since: float | None = None  # first accepted state since the last tick (None: none)
    last_accept: float | None = None
    events: dict[str, float] = field(default_factory=dict)   # WARN reason -> last time


def evaluate(f: HealthFacts, now: float, period: float, state_timeout: float,
             warn_hold: float) -> tuple[int, str, str]:
    """Return ``(level, reason, message)`` for the facts at ``now`` (caller's monotonic s)."""
    if not f.active:
        return WARN, 'inactive', REASON_TEXT['inactive']
    if not f.clock_ok:
        return ERROR, 'no_clock', REASON_TEXT['no_clock']
    if f.received == 0:
        return WARN, 'no_state', REASON_TEXT['no_state']
    if f.safe_text:
        return ERROR, 'safe', f'safe state: {f.safe_text}'
    if not f.lockstep and f.last_accept is not None and now - f.last_accept <= state_timeout:
        since = f.untick_since
        if since is not None and now - since > max(5.0 * period, 0.5):
            return ERROR, 'not_stepping', REASON_TEXT['not_stepping']
    for reason in WARN_REASONS:
        t = f.events.get(reason)
        if t is not None and now - t <= warn_hold:
            return WARN, reason, REASON_TEXT[reason]
    return OK, 'ok', REASON_TEXT['ok']


class DiagnosticsGate:
    """
    Decide when to publish diagnostics.

    At once on a change, at most one change per ``min_interval`` (a flapping status cannot
    flood; the latest is published when the interval ends), and a heartbeat every
    ``heartbeat`` seconds.
    """

    def __init__(self, min_interval: float = 0.2, heartbeat: float = 1.0) -> None:
        self.min_interval = float(min_interval)
        self.heartbeat = float(heartbeat)
        self._last: float | None = None
        self._dirty = False

    def due(self, changed: bool, now: float) -> bool:
        """Return True if a status should be published at ``now`` (caller's monotonic s)."""
        self._dirty = self._dirty or changed
        last = self._last
        if last is None or (self._dirty and now - last >= self.min_interval) or (
                now - last >= self.heartbeat):
            self._last = now
            self._dirty = False
            return True
        return False


class Throttle:
    """At most one pass per ``period`` seconds per key (the caller's clock)."""

    def __init__(self, period: float = 5.0) -> None:
        self.period = float(period)
        self._last: dict[str, float] = {}

    def __call__(self, key: str, now: float) -> bool:
        """Return True (and remember ``now``) if ``key`` may pass at ``now``."""
        t = self._last.get(key)
        if t is not None and now - t < self.period:
            return False
        self._last[key] = now
        return True
