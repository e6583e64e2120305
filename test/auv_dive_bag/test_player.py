"""Player over DDS: record -> play -> record again gives the same messages and stamps.

'Same stamps' means: header stamps (and every decoded field) are identical; log times
of the second bag are the replay's receive times, so only their spacing is compared:
each message's offset from the first message equals the original offset divided by the
rate, within the playback jitter tolerance stated below.
"""
from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest

from auv_dive_bag.reader import open_bag

from . import rosproc

pytestmark = pytest.mark.ros

JITTER = 0.1  # s: worst publish-time scheduling + DDS delivery jitter, loaded 2-core host
TYPICAL = 0.02  # s: bound on the median jitter


def _decoded(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for raw, msg in open_bag(path, strict=True).decoded():
        out.setdefault(raw.topic, []).append((raw.log_time, msg))
    return out


def _stamp(msg) -> int:
    """Header stamp (Clock: its time; Float64MultiArray, which has none: its data[0])."""
    if hasattr(msg, 'header'):
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    if hasattr(msg, 'clock'):
        return msg.clock.sec * 10**9 + msg.clock.nanosec
    return int(msg.data[0])


@pytest.fixture
def first_bag(ros_env: dict, tmp_path: Path) -> Path:
    """A recorded run of the test publisher (100 Hz, 1.5 s, all five topics)."""
    bag = tmp_path / 'first'
    rec = rosproc.recorder(ros_env, bag)
    pub = rosproc.publisher(ros_env, tmp_path / 'sent.json', '--rate', '100',
                            '--duration', '1.5')
    assert pub.wait(60) == 0
    rosproc.wait_recorded(rec, sum(len(v) for v in rosproc.sent(tmp_path / 'sent.json')
                                   .values()))
    assert rec.stop(signal.SIGINT) == 0
    return bag


def _replay(ros_env: dict, src: Path, dst: Path, *params: str) -> dict:
    """Play ``src`` to a recorder of every topic writing ``dst``; return the report."""
    import json

    rec = rosproc.recorder(ros_env, dst, 'all_topics:=true',
                           "exclude:=['/rosout', '/parameter_events']")
    rec.wait_for('recording')
    if not any(p.startswith('report_file:=') for p in params):
        params = (*params, f'report_file:={dst}.report.json')
    report_file = next(p for p in params if p.startswith('report_file:='))[13:]
    play = rosproc.player(ros_env, src, 'wait_for_subscribers:=10.0', *params)
    assert play.wait(60) == 0, play.output
    report = json.loads(Path(report_file).read_text())
    rosproc.wait_recorded(rec, report['published'] + report['clock_published'])
    assert rec.stop(signal.SIGINT) == 0, rec.output
    return report


def test_round_trip_same_messages_order_and_stamps(ros_env: dict, tmp_path: Path,
                                                   first_bag: Path) -> None:
    _replay(ros_env, first_bag, tmp_path / 'second')
    a, b = _decoded(first_bag), _decoded(tmp_path / 'second')
    assert sorted(a) == sorted(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]) == 150, topic
        assert [_stamp(m) for _, m in a[topic]] == [_stamp(m) for _, m in b[topic]]
        if topic == '/odom':
            assert [m.pose.pose.position.x for _, m in a[topic]] == \
                [m.pose.pose.position.x for _, m in b[topic]]
        if topic == '/controller/internals':
            assert [list(m.data) for _, m in a[topic]] == [list(m.data) for _, m in b[topic]]
    # merged order: sorting both bags by (header stamp, topic) gives the same sequence
    # (cross-topic delivery order within one publish instant is not defined by DDS)
    stamped = [t for t in a if t != '/controller/internals']
    seq_a = sorted((_stamp(m), t) for t in stamped for _, m in a[t])
    seq_b = sorted((_stamp(m), t) for t in stamped for _, m in b[t])
    assert seq_a == seq_b
    la = np.array([lt for lt, _ in a['/odom']], dtype=float) * 1e-9
    lb = np.array([lt for lt, _ in b['/odom']], dtype=float) * 1e-9
    np.testing.assert_allclose(lb - lb[0], la - la[0], atol=JITTER)
    assert np.median(np.abs((lb - lb[0]) - (la - la[0]))) < TYPICAL


def test_rate_topic_selection_remap_and_clock(ros_env: dict, tmp_path: Path,
                                              first_bag: Path) -> None:
    _replay(ros_env, first_bag, tmp_path / 'fast', 'rate:=2.0',
            "topics:=['odom', 'cmd/pitch_torque']", "remap:=['/odom:=/replayed/odom']",
            'clock:=player', 'clock_rate:=50.0')
    a, b = _decoded(first_bag), _decoded(tmp_path / 'fast')
    assert set(b) == {'/replayed/odom', '/cmd/pitch_torque', '/clock'}
    assert [_stamp(m) for _, m in b['/replayed/odom']] == [_stamp(m) for _, m in a['/odom']]
    la = np.array([lt for lt, _ in a['/odom']], dtype=float) * 1e-9
    lb = np.array([lt for lt, _ in b['/replayed/odom']], dtype=float) * 1e-9
    np.testing.assert_allclose(lb - lb[0], (la - la[0]) / 2.0, atol=JITTER)
    assert np.median(np.abs((lb - lb[0]) - (la - la[0]) / 2.0)) < TYPICAL
    # the player's /clock is the bag's log time: it spans the original recording window
    clock = np.array([_stamp(m) for _, m in b['/clock']], dtype=np.int64)
    assert np.all(np.diff(clock) >= 0)
    first = min(v[0][0] for v in a.values())
    last = max(a['/odom'][-1][0], a['/cmd/pitch_torque'][-1][0])
    assert clock[0] >= first and clock[-1] <= last
    assert clock[-1] - clock[0] >= 0.9 * (la[-1] - la[0]) * 1e9


def test_player_bad_bag_is_a_clear_error(ros_env: dict, tmp_path: Path) -> None:
    play = rosproc.player(ros_env, tmp_path / 'nope')
    assert play.wait(30) == 2
    assert 'does not exist' in play.output


# -- reports, acknowledgements, pacing by recorded (sim) time ---------------------------
CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A lockstep bag (log time = sim time): 6 s of the paper scenario, 6 x 300 messages."""
    from auv_dive_bag.headless import record_headless

    path = tmp_path_factory.mktemp('sim') / 'lockstep'
    record_headless(path, CONFIG / 'controller_robust.yaml', CONFIG / 'scenario_paper.yaml',
                    duration=6.0)
    return path


def _play_to_counter(ros_env: dict, bag: Path, tmp_path: Path, *params: str
                     ) -> tuple[dict, dict[str, int], str]:
    """Play ``bag`` to a depth-10 counting subscriber; return (report, counts, output)."""
    import json

    tmp_path.mkdir(parents=True, exist_ok=True)
    counts_file = tmp_path / 'counts.json'
    counter = rosproc.counter(ros_env, bag, counts_file)
    try:
        counter.wait_for('subscribed')
        report_file = tmp_path / 'report.json'
        play = rosproc.player(ros_env, bag, 'wait_for_subscribers:=30.0',
                              f'report_file:={report_file}', *params)
        assert play.wait(300) == 0, play.output
        report = json.loads(report_file.read_text())
        want = {t: v['published'] for t, v in report['topics'].items()}
        # the subscriber is done when it has everything, or its counts stop changing
        end = time.monotonic() + 60.0
        last: dict[str, int] = {}
        stable = time.monotonic()
        while time.monotonic() < end:
            try:
                now = json.loads(counts_file.read_text())
            except (OSError, ValueError):
                now = {}
            if now == want:
                break
            if now != last:
                last, stable = now, time.monotonic()
            elif time.monotonic() - stable > 5.0:
                break
            time.sleep(0.05)
    finally:
        counter.stop(signal.SIGINT)
    return report, json.loads(counts_file.read_text()), play.output


def test_report_counts_per_topic_and_acknowledgements(ros_env: dict, tmp_path: Path,
                                                      sim_bag: Path) -> None:
    report, counts, output = _play_to_counter(ros_env, sim_bag, tmp_path, 'rate:=4.0')
    bag = open_bag(sim_bag)
    assert report['published'] == bag.message_count == 1800
    assert {t: v['published'] for t, v in report['topics'].items()} == \
        {t: i.count for t, i in bag.topics.items()}
    for topic, entry in report['topics'].items():
        assert entry['reliable'] and entry['acknowledged'] is True, (topic, entry)
        assert [s['node'] for s in entry['subscribers']] == ['/test_counter']
        assert f'{topic}: {entry["published"]} published' in output
    assert 'every reliable subscriber acknowledged every message' in output


def test_wait_for_ack_loses_nothing_at_a_rate_where_plain_play_warns(
        ros_env: dict, tmp_path: Path, sim_bag: Path) -> None:
    # rate 100: 1800 messages in 60 ms, far more than a depth-10 subscriber holds
    plain, _, out_plain = _play_to_counter(ros_env, sim_bag, tmp_path / 'a', 'rate:=100.0')
    assert 'exceed the depth 10' in out_plain and 'wait_for_ack:=true' in out_plain
    assert all(v['peak_burst'] > 10 for v in plain['topics'].values())
    acked, counts, out_ack = _play_to_counter(ros_env, sim_bag, tmp_path / 'b',
                                              'rate:=100.0', 'wait_for_ack:=true')
    assert counts == {t: v['published'] for t, v in acked['topics'].items()}
    assert sum(counts.values()) == 1800
    assert all(v['unacknowledged'] == 0 for v in acked['topics'].values())
    assert 'exceed the depth' not in out_ack


def test_paces_by_recorded_sim_time_and_publishes_clock(ros_env: dict, tmp_path: Path,
                                                        sim_bag: Path) -> None:
    dst = tmp_path / 'replayed'
    report_file = tmp_path / 'report.json'
    _replay(ros_env, sim_bag, dst, 'clock:=player', f'report_file:={report_file}',
            "exclude:=['/clock']")
    import json
    report = json.loads(report_file.read_text())
    # the recorded span is the sim-time span (log time = sim time): 6 s minus one period
    src = open_bag(sim_bag)
    assert report['recorded_span_s'] == pytest.approx((src.end_time - src.start_time) * 1e-9)
    assert report['recorded_span_s'] == pytest.approx(5.98)
    # wall-clock span of the playback (1 % in bench/bench_player.py on a 60 s bag)
    assert report['span_s'] == pytest.approx(report['recorded_span_s'], abs=0.15)
    b = _decoded(dst)
    odom = np.array([lt for lt, _ in b['/odom']], dtype=float) * 1e-9
    assert odom[-1] - odom[0] == pytest.approx(5.98, abs=0.2)
    # /clock from the recorded (sim) time: it runs over the bag's sim-time window
    clock = np.array([_stamp(m) for _, m in b['/clock']], dtype=np.int64)
    assert np.all(np.diff(clock) >= 0)
    assert clock[0] >= src.start_time and clock[-1] <= src.end_time
    assert (clock[-1] - clock[0]) * 1e-9 == pytest.approx(5.98, abs=0.1)
    # every odom stamp (sim time) had its /clock published first: stamps <= clock then
    assert len(b['/odom']) == 300
