"""BagWriter: rosbag2 layout read back by rosbags and by mcap + mcap-ros2-support."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from auv_dive_bag.errors import BagExistsError, BagWriteError
from auv_dive_bag.msgdefs import typestore
from auv_dive_bag.reader import open_bag
from auv_dive_bag.writer import BagWriter, qos_dict

from .conftest import write_bag


def test_rosbags_reads_and_decodes(small_bag: Path) -> None:
    with AnyReader([small_bag], default_typestore=typestore()) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {
            '/odom': 200, '/reference/depth': 100}
        odom = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                reader.messages(connections=[c for c in reader.connections
                                             if c.topic == '/odom'])]
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert [m.pose.pose.position.x for m in odom] == [float(k) for k in range(200)]
    np.testing.assert_array_equal(odom[7].pose.covariance, np.arange(36) * 7.0)
    assert odom[3].header.stamp.nanosec == 30_000_000
    assert qos['/reference/depth'].reliability.name == 'BEST_EFFORT'
    assert qos['/reference/depth'].depth == 5


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_mcap_ros2_decodes_chunked_compressed(tmp_path: Path, compression: str) -> None:
    write_bag(tmp_path / 'b', compression=compression, chunk_size=2048)
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        header = reader.get_header()
        decoded = [(c.topic, d) for _, c, _, d in reader.iter_decoded_messages()]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == 'ros2'
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    chunks = list(summary.chunk_indexes)
    assert len(chunks) > 3  # small chunk size -> several chunks
    assert {c.compression for c in chunks} == {'' if compression == 'none' else compression}
    ref = [m.data for t, m in decoded if t == '/reference/depth']
    assert ref == [0.5 * k for k in range(0, 200, 2)]
    odom = [m for t, m in decoded if t == '/odom']
    assert [m.twist.twist.angular.y for m in odom][:3] == [0.0, 1e-3, 2e-3]
    ch = next(c for c in summary.channels.values() if c.topic == '/odom')
    assert yaml.safe_load(ch.metadata['offered_qos_profiles'])[0]['reliability'] == 'reliable'
    assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
    info = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert info['message_count'] == 300
    assert metadata['auv_dive.run_config']['scenario'] == 'unit-test'


def test_metadata_yaml_is_rosbag2_v9(small_bag: Path) -> None:
    meta = yaml.safe_load((small_bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['small_0.mcap']
    assert meta['message_count'] == 300
    assert meta['starting_time']['nanoseconds_since_epoch'] == 1_000_000_000
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert topics['/odom']['message_count'] == 200
    qos = topics['/reference/depth']['topic_metadata']['offered_qos_profiles']
    assert qos[0]['reliability'] == 'best_effort' and qos[0]['deadline']['sec'] == 9223372036
    assert meta['custom_data']['purpose'] == 'test'
    assert meta['custom_data']['auv_dive.package_version']
    assert meta['ros_distro'] == 'jazzy'


def test_duration_is_last_minus_first_log_time(small_bag: Path) -> None:
    meta = yaml.safe_load((small_bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    # last odom at 1 s + 199 * 10 ms, last Float64 at 1 s + 198 * 10 ms + 1 ns
    assert meta['duration']['nanoseconds'] == 199 * 10_000_000


def test_existing_path_is_refused_at_start(small_bag: Path) -> None:
    with pytest.raises(BagExistsError, match='exists already'):
        BagWriter(small_bag)


def test_unwritable_parent_is_refused_at_start(tmp_path: Path) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    with pytest.raises(BagWriteError, match='cannot create|not a directory'):
        BagWriter(blocker / 'bag')
    with pytest.raises(BagWriteError):
        BagWriter('/proc/auv_dive_bag_test/bag')


def test_bad_settings_named(tmp_path: Path) -> None:
    with pytest.raises(BagWriteError, match='compression'):
        BagWriter(tmp_path / 'x', compression='bz2')
    with pytest.raises(BagWriteError, match='chunk_interval'):
        BagWriter(tmp_path / 'y', chunk_interval=0.0)


def test_time_bounded_flush_makes_messages_readable_before_close(tmp_path: Path) -> None:
    w = write_bag(tmp_path / 'open', n=50, chunk_size=10**9, chunk_interval=0.05, close=False)
    time.sleep(0.06)
    w.flush_if_due()  # what the recorder's timer does
    with pytest.warns(UserWarning, match='unfinished'):
        bag = open_bag(tmp_path / 'open')
    assert bag.topics['/odom'].count == 50 and bag.topics['/reference/depth'].count == 25
    w.close()
    assert open_bag(tmp_path / 'open').finished


def test_qos_dict_durations() -> None:
    q = qos_dict(deadline_ns=1_500_000_000, lifespan_ns=None)
    assert q['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    assert q['lifespan'] == {'sec': 9223372036, 'nsec': 854775807}
