"""Replay input: direct CDR fields equal rosbags' and mcap-ros2's; the fast record walk."""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from auv_dive_bag import replay_input as rin
from auv_dive_bag.headless import record_headless
from auv_dive_bag.msgdefs import typestore
from auv_dive_bag.reader import open_bag
from auv_dive_bag.replay import replay_controller
from auv_dive_bag.writer import BagWriter, qos_dict

from .conftest import write_bag
from .real_bags import node_lockstep_bag, node_realtime_bag  # noqa: F401  (module fixtures)

TYPES = (rin.ODOMETRY, rin.WRENCH_STAMPED, rin.FLOAT64, rin.FLOAT64_MULTI_ARRAY)


@pytest.fixture(scope='module')
def headless_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """5 s of the paper scenario (robust law) written headless: every replayed type."""
    from test.conftest import CONFIG
    path = tmp_path_factory.mktemp('replay_input') / 'lockstep'
    record_headless(path, CONFIG / 'controller_robust.yaml', CONFIG / 'scenario_paper.yaml',
                    duration=5.0)
    return path


def _mcap_ros2_fields(msgtype: str, m: Any) -> Any:
    """The replay's fields of an mcap-ros2 decoded message (an independent decoder)."""
    if msgtype == rin.ODOMETRY:
        p, o = m.pose.pose.position, m.pose.pose.orientation
        lin, ang = m.twist.twist.linear, m.twist.twist.angular
        return (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.header.frame_id,
                m.child_frame_id,
                (p.x, p.y, p.z, o.x, o.y, o.z, o.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))
    if msgtype == rin.WRENCH_STAMPED:
        return (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.header.frame_id,
                m.wrench.torque.y)
    if msgtype == rin.FLOAT64:
        return m.data
    label = m.layout.dim[0].label if m.layout.dim else ''
    return (tuple(label.split(',')) if label else ()), tuple(m.data)


def _check_bag(path: Path) -> dict[str, int]:
    """Decode every message of the four types three ways; return counts per type."""
    bag = open_bag(path)
    topics = [t for t, i in bag.topics.items() if i.msgtype in TYPES]
    fast = {t: rin.decoder(bag.topics[t].msgtype, bag.topics[t].rihs01) for t in topics}
    slow = {t: rin.decoder(bag.topics[t].msgtype, fast=False) for t in topics}
    mine = rin.raw_messages(bag, topics)
    with open(bag.mcap_path, 'rb') as f:
        other = [(c.topic, m.log_time, s.name, d) for s, c, m, d in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=topics, log_time_order=False)]
    assert [(t, lt) for t, lt, _ in mine] == [(t, lt) for t, lt, _, _ in other]
    counts: dict[str, int] = {}
    for (topic, _, data), (_, _, msgtype, decoded) in zip(mine, other):
        got = fast[topic](data)
        assert got == slow[topic](data) == _mcap_ros2_fields(msgtype, decoded), topic
        counts[msgtype] = counts.get(msgtype, 0) + 1
    return counts


def test_fields_equal_rosbags_and_mcap_ros2_on_a_headless_bag(headless_bag: Path) -> None:
    counts = _check_bag(headless_bag)
    assert counts[rin.ODOMETRY] == counts[rin.WRENCH_STAMPED] == 250
    assert counts[rin.FLOAT64_MULTI_ARRAY] == 500     # sim/truth + controller/internals


@pytest.mark.ros
def test_fields_equal_rosbags_and_mcap_ros2_on_real_node_bags(
        node_lockstep_bag: Path, node_realtime_bag: Path) -> None:  # noqa: F811
    # Fast DDS serialized these (padding bytes left as they were): same fields.
    for bag in (node_lockstep_bag, node_realtime_bag):
        counts = _check_bag(bag)
        assert counts[rin.ODOMETRY] > 300 and counts[rin.WRENCH_STAMPED] > 300
        assert counts[rin.FLOAT64_MULTI_ARRAY] > 600


def _msg(msgtype: str, **kw: Any) -> Any:
    ts = typestore().types
    stamp = ts['builtin_interfaces/msg/Time'](kw.get('sec', 12), kw.get('nsec', 345))
    header = ts['std_msgs/msg/Header'](stamp, kw.get('frame', 'odom'))
    vec = ts['geometry_msgs/msg/Vector3']
    if msgtype == rin.ODOMETRY:
        pose = ts['geometry_msgs/msg/Pose'](ts['geometry_msgs/msg/Point'](1.5, -2.25, -7.0),
                                            ts['geometry_msgs/msg/Quaternion'](0.1, -0.2,
                                                                               0.3, 0.9))
        twist = ts['geometry_msgs/msg/Twist'](vec(1.54, 0.01, -0.02), vec(1e-3, 2e-3, -3e-3))
        cov = np.arange(36, dtype=np.float64)
        return ts[rin.ODOMETRY](header, kw.get('child', 'base_link'),
                                ts['geometry_msgs/msg/PoseWithCovariance'](pose, cov),
                                ts['geometry_msgs/msg/TwistWithCovariance'](twist, -cov))
    if msgtype == rin.WRENCH_STAMPED:
        return ts[rin.WRENCH_STAMPED](header, ts['geometry_msgs/msg/Wrench'](
            vec(1.0, 2.0, 3.0), vec(4.0, -123.456, 6.0)))
    if msgtype == rin.FLOAT64:
        return ts[rin.FLOAT64](kw.get('data', -0.125))
    dim = ts['std_msgs/msg/MultiArrayDimension']
    dims = [dim(label, n, n) for label, n in kw.get('dims', [('t,tau', 2)])]
    return ts[rin.FLOAT64_MULTI_ARRAY](ts['std_msgs/msg/MultiArrayLayout'](dims, 0),
                                       np.array(kw.get('data', [0.5, -1.5]), dtype=float))


def _cdr(message: Any, msgtype: str, little: bool = True) -> bytes:
    return bytes(typestore().serialize_cdr(message, msgtype, little_endian=little))


@pytest.mark.parametrize('msgtype,kw', [
    (rin.ODOMETRY, {}),
    (rin.ODOMETRY, {'frame': 'odom_ned', 'child': 'base_link_frd'}),
    (rin.ODOMETRY, {'frame': '', 'child': ''}),
    (rin.ODOMETRY, {'frame': 'a_much_longer_frame_name', 'child': 'x', 'sec': -5}),
    (rin.WRENCH_STAMPED, {'frame': 'base_link_frd'}),
    (rin.WRENCH_STAMPED, {'frame': 'abc'}),
    (rin.FLOAT64, {'data': math.inf}),
    (rin.FLOAT64_MULTI_ARRAY, {}),
    (rin.FLOAT64_MULTI_ARRAY, {'dims': [], 'data': [1.0, 2.0, 3.0]}),
    (rin.FLOAT64_MULTI_ARRAY, {'dims': [('', 0)], 'data': []}),
    (rin.FLOAT64_MULTI_ARRAY, {'dims': [('abc', 3), ('x,y', 2)], 'data': [1.0, 2.0]}),
])
def test_fields_equal_rosbags_for_each_layout(msgtype: str, kw: dict[str, Any]) -> None:
    fast, slow = rin.decoder(msgtype), rin.decoder(msgtype, fast=False)
    data = _cdr(_msg(msgtype, **kw), msgtype)
    assert fast(data) == slow(data)
    big = _cdr(_msg(msgtype, **kw), msgtype, little=False)      # rosbags decodes that one
    assert fast(big) == slow(big) == fast(data)


def test_odometry_layout_cache_follows_changing_frame_ids() -> None:
    # The cached layout is keyed by the frame-id bytes: a change of frame id (and so of
    # the pose offset) mid-stream is decoded afresh, never read at the old offset.
    fast, slow = rin.decoder(rin.ODOMETRY), rin.decoder(rin.ODOMETRY, fast=False)
    for frame, child in [('odom', 'base_link'), ('odom', 'base_link'), ('odom_ned', 'x'),
                         ('odom', 'base_link_frd'), ('', ''), ('odom', 'base_link')]:
        data = _cdr(_msg(rin.ODOMETRY, frame=frame, child=child), rin.ODOMETRY)
        assert fast(data) == slow(data)


def test_malformed_message_fails_as_rosbags_does() -> None:
    data = _cdr(_msg(rin.ODOMETRY), rin.ODOMETRY)[:100]
    with pytest.raises(Exception) as fast_exc:
        rin.decoder(rin.ODOMETRY)(data)
    with pytest.raises(Exception) as slow_exc:
        rin.decoder(rin.ODOMETRY, fast=False)(data)
    assert type(fast_exc.value) is type(slow_exc.value)


def test_direct_decoders_follow_the_jazzy_definitions() -> None:
    from auv_dive_bag.msgdefs import msgdef
    assert set(rin.JAZZY_HASHES) == set(rin.FAST_TYPES) == set(TYPES)
    for msgtype, rihs in rin.JAZZY_HASHES.items():
        assert msgdef(msgtype)[1] == rihs, msgtype


def test_other_type_hash_is_decoded_by_rosbags() -> None:
    decode = rin.decoder(rin.FLOAT64, 'RIHS01_' + '0' * 64)
    assert decode.__name__ == 'float64'             # the rosbags path, not the direct one
    assert decode(_cdr(_msg(rin.FLOAT64), rin.FLOAT64)) == -0.125


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_fast_walk_equals_the_bag_reader(tmp_path: Path, compression: str) -> None:
    write_bag(tmp_path / 'b', compression=compression)
    bag = open_bag(tmp_path / 'b')
    for topics in (['odom'], ['reference/depth'], ['/odom', 'reference/depth']):
        want = [(m.topic, m.log_time, m.data) for m in bag.messages(topics)]
        assert rin.raw_messages(bag, topics) == want
        assert list(rin.messages(bag, topics)) == want


def test_unchunked_messages_are_walked(tmp_path: Path) -> None:
    from mcap.writer import Writer
    path = tmp_path / 'plain.mcap'
    data = _cdr(_msg(rin.FLOAT64, data=2.5), rin.FLOAT64)
    with open(path, 'wb') as f:
        w = Writer(f, use_chunking=False)
        w.start('ros2', 'test')
        sid = w.register_schema(rin.FLOAT64, 'ros2msg', b'float64 data')
        cid = w.register_channel('/reference/depth', 'cdr', sid)
        for k in range(3):
            w.add_message(cid, k, data, k)
        w.finish()
    bag = open_bag(path)
    assert rin.raw_messages(bag, ['reference/depth']) == [
        ('/reference/depth', k, data) for k in range(3)]


def test_truncated_or_corrupt_bag_goes_through_the_bag_reader(tmp_path: Path) -> None:
    write_bag(tmp_path / 'src')
    src = (tmp_path / 'src' / 'src_0.mcap').read_bytes()
    # cut mid-file: unfinished; the fast walk refuses, messages() gives the reader's prefix
    (tmp_path / 'cut').mkdir()
    (tmp_path / 'cut' / 'cut_0.mcap').write_bytes(src[:len(src) // 2])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        cut = open_bag(tmp_path / 'cut')
        with pytest.raises(rin.NotClean):
            rin.raw_messages(cut, ['odom'])
        want = [(m.topic, m.log_time, m.data) for m in cut.messages(['odom'])]
        assert 0 < len(want) < 200
        assert list(rin.messages(cut, ['odom'])) == want
    # one flipped byte inside a chunk of a finished bag: the chunk CRC catches it
    with open(tmp_path / 'src' / 'src_0.mcap', 'rb') as f:
        first = make_reader(f).get_summary().chunk_indexes[1]
    bad = bytearray(src)
    bad[first.chunk_start_offset + first.chunk_length - 20] ^= 0xFF
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'bad_0.mcap').write_bytes(bytes(bad))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        damaged = open_bag(tmp_path / 'bad')
        with pytest.raises(rin.NotClean, match='CRC|size|chunk'):
            rin.raw_messages(damaged, ['odom'])
        assert list(rin.messages(damaged, ['odom'])) == [
            (m.topic, m.log_time, m.data) for m in damaged.messages(['odom'])]


def test_replay_fast_and_rosbags_reading_agree(headless_bag: Path, tmp_path: Path) -> None:
    # The same replay with both readers, including a state that does not convert.
    res = [replay_controller(headless_bag, fast_read=f) for f in (True, False)]
    for a in ('t', 'tau_replay', 'tau_recorded', 'internals'):
        np.testing.assert_array_equal(getattr(res[0], a), getattr(res[1], a))
    assert res[0].max_abs_diff == 0.0 and res[0].matched == 250
    src = open_bag(headless_bag)
    with BagWriter(tmp_path / 'bad', run_config=src.run_config) as w:
        ids = {t: w.add_topic(t, i.msgtype, i.qos or [qos_dict()])
               for t, i in src.topics.items()}
        for raw in src.messages(['/odom', '/cmd/pitch_torque']):
            data = raw.data
            if raw.topic == '/odom' and raw.log_time == 100 * 20_000_000:
                m = typestore().deserialize_cdr(data, raw.msgtype)
                m.child_frame_id = 'nowhere'
                data = _cdr(m, raw.msgtype)
            w.write(ids[raw.topic], raw.log_time, data)
    res = [replay_controller(tmp_path / 'bad', fast_read=f) for f in (True, False)]
    np.testing.assert_array_equal(res[0].tau_replay, res[1].tau_replay)
    assert res[0].tau_replay[100] == 0.0 != res[0].tau_recorded[100]
