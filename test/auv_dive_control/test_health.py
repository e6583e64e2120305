"""Health evaluation, the diagnostics gate and the log throttle."""
from __future__ import annotations

from auv_dive_control.health import (ERROR, OK, REASON_TEXT, WARN, WARN_REASONS,
                                     DiagnosticsGate, HealthFacts, Throttle, evaluate)


def test_reasons_in_priority_order_with_stable_texts() -> None:
    f = HealthFacts(lockstep=False)
    assert evaluate(f, 0.0, 0.02, 0.5, 2.0) == (WARN, 'no_state', REASON_TEXT['no_state'])
    f.clock_ok = False
    assert evaluate(f, 0.0, 0.02, 0.5, 2.0)[:2] == (ERROR, 'no_clock')
    f.active = False
    assert evaluate(f, 0.0, 0.02, 0.5, 2.0)[:2] == (WARN, 'inactive')
    f.active, f.clock_ok, f.received = True, True, 1
    f.last_accept, f.last_tick = 1.0, 1.0
    assert evaluate(f, 1.0, 0.02, 0.5, 2.0)[:2] == (OK, 'ok')
    for reason in reversed(WARN_REASONS):
        f.events[reason] = 1.0
        assert evaluate(f, 1.0, 0.02, 0.5, 2.0) == (WARN, reason, REASON_TEXT[reason])
    assert evaluate(f, 3.1, 0.02, 5.0, 2.0)[:2] == (OK, 'ok')      # no state waits a tick
    f.untick_since = 1.0                 # states since 1.0 s, no tick for 2.1 s
    assert evaluate(f, 3.1, 0.02, 5.0, 2.0)[1] == 'not_stepping'
    f.untick_since = 2.9                 # the first state after a stall of the source
    assert evaluate(f, 3.1, 0.02, 5.0, 2.0)[1] != 'not_stepping'
    f.last_tick, f.untick_since = 3.1, None
    assert evaluate(f, 3.1, 0.02, 5.0, 2.0)[:2] == (OK, 'ok')      # warnings held 2 s
    f.safe_text = 'state stale'
    assert evaluate(f, 3.1, 0.02, 5.0, 2.0) == (ERROR, 'safe', 'safe state: state stale')


def test_gate_publishes_changes_at_most_every_interval_and_a_heartbeat() -> None:
    gate = DiagnosticsGate(min_interval=0.2, heartbeat=1.0)
    assert gate.due(True, 0.0)
    assert not gate.due(True, 0.05)           # a flap: deferred ...
    assert not gate.due(False, 0.1)
    assert gate.due(False, 0.2)               # ... published when the interval ends
    assert not gate.due(False, 0.5)
    assert gate.due(False, 1.2)               # heartbeat
    published = sum(gate.due(k % 2 == 0, 2.0 + 0.001 * k) for k in range(1000))
    assert published <= 6                     # 1000 changes in 1 s: at most 1 per 0.2 s


def test_throttle_one_per_period_per_key() -> None:
    th = Throttle(5.0)
    assert th('a', 0.0) and not th('a', 4.9) and th('b', 4.9) and th('a', 5.0)
