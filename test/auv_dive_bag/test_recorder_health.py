"""Recorder health on /diagnostics (REP 107): periodic OK/WARN, text changes with state."""
from __future__ import annotations

import signal
from pathlib import Path

import pytest

from auv_dive_bag.reader import open_bag

from . import rosproc
from .rosproc import StatusProbe, values

pytestmark = pytest.mark.ros

OK, WARN = b'\x00', b'\x01'


def test_status_ok_and_warn_change_text_only_with_state(ros_env: dict,
                                                        tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    with StatusProbe() as probe:
        rec = rosproc.recorder(ros_env, bag, 'log_time:=sim', 'status_period:=0.2',
                               'stall_timeout:=1.5',
                               "topics:=['odom', 'clock', 'diagnostics']")
        try:
            first = probe.wait_for(lambda s: True, 'at all')
            # sim log time and no /clock yet
            assert (first.level, first.message) == (WARN, 'waiting for /clock (log_time: sim)')
            pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '100',
                                    '--duration', '3', '--lockstep', '0.02', '--topics',
                                    'odom,clock,diagnostics')
            probe.wait_for(lambda s: s.level == OK and int(values(s)['messages']) > 0,
                           'OK with messages')
            assert pub.wait(60) == 0, pub.output
            sent = rosproc.sent(tmp_path / 'sent.json')
            n_sent = sum(len(v) for v in sent.values())
            stalled = probe.wait_for(lambda s: s.level == WARN and 'no message' in s.message,
                                     'WARN stalled')
            assert stalled.message == 'no message for 1.5 s'
            assert int(values(stalled)['messages']) == n_sent
        finally:
            assert rec.stop(signal.SIGINT) == 0, rec.output
        statuses = list(probe.statuses)
    states = [(s.level, s.message) for s in statuses]
    changes = [st for i, st in enumerate(states) if i == 0 or st != states[i - 1]]
    assert changes == [(WARN, 'waiting for /clock (log_time: sim)'), (OK, 'recording'),
                       (WARN, 'no message for 1.5 s')], changes
    ok = [s for s in statuses if s.level == OK]
    counts = [int(values(s)['messages']) for s in ok]
    assert counts == sorted(counts) and len(set(counts)) >= 2   # values move, text stays
    for s in statuses:
        v = values(s)
        assert set(v) == {'bag', 'log_time', 'messages', 'topics', 'bytes', 'write errors',
                          'held'}
        assert v['write errors'] == '0' and v['bag'] == str(bag)
        assert s.hardware_id == statuses[0].hardware_id
        assert s.hardware_id.endswith(f'/auv_dive_recorder/{rec.popen.pid}')
    assert int(values(statuses[-1])['topics']) == 3
    assert int(values(statuses[-1])['bytes']) > 0
    # the recorder's own statuses are not in the bag: /diagnostics holds what was sent
    b = open_bag(bag, strict=True)
    assert b.topics['/diagnostics'].count == len(sent['diagnostics'])
    assert b.message_count == n_sent
    assert 'status WARN: no message for 1.5 s' in rec.output
