"""recover: rebuild a finished bag from an unfinished/truncated MCAP."""
from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

from auv_dive_bag.errors import BagReadError
from auv_dive_bag.msgdefs import typestore
from auv_dive_bag.reader import open_bag
from auv_dive_bag.recover import recover

from .conftest import write_bag


def _prefix_count(path: Path) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        return open_bag(path).topics['/odom'].count


def test_recover_unfinished_in_place(tmp_path: Path) -> None:
    w = write_bag(tmp_path / 'run', n=300, chunk_size=2048, close=False)
    w.flush()  # the recorder flushes at least every max_chunk_interval
    assert not (tmp_path / 'run' / 'metadata.yaml').exists()
    res = recover(tmp_path / 'run')
    assert res.messages == 450 and res.topics == {'/odom': 300, '/reference/depth': 150}
    assert res.backup is not None and res.backup.name == 'run_0.mcap.unfinished'
    assert 'recovered 450 messages' in res.summary()
    bag = open_bag(tmp_path / 'run', strict=True)
    assert bag.finished and bag.run_config['scenario'] == 'unit-test'
    assert bag.topics['/reference/depth'].qos[0]['reliability'] == 'best_effort'
    with AnyReader([tmp_path / 'run'], default_typestore=typestore()) as reader:
        xs = [reader.deserialize(raw, c.msgtype).pose.pose.position.x
              for c, _, raw in reader.messages() if c.topic == '/odom']
    assert xs == [float(k) for k in range(300)]
    meta = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == 450
    w._file.close()  # abandon the original writer (as a killed recorder would)


def test_recover_truncated_mid_chunk_keeps_complete_chunks(small_bag: Path,
                                                           tmp_path: Path) -> None:
    data = (small_bag / 'small_0.mcap').read_bytes()
    (tmp_path / 'cut').mkdir()
    (tmp_path / 'cut' / 'small_0.mcap').write_bytes(data[:len(data) // 2])
    expected = _prefix_count(tmp_path / 'cut')
    assert 0 < expected < 200
    res = recover(tmp_path / 'cut', output=tmp_path / 'fixed', compression='lz4')
    assert res.topics['/odom'] == expected
    assert res.bytes_kept < res.bytes_total == len(data) // 2
    bag = open_bag(tmp_path / 'fixed', strict=True)
    assert [m.pose.pose.position.x for _, m in bag.decoded(['odom'])] == \
        [float(k) for k in range(expected)]
    assert (tmp_path / 'cut' / 'small_0.mcap').exists()  # original untouched


def test_recover_nothing_readable_is_an_error(tmp_path: Path) -> None:
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'empty' / 'empty_0.mcap').write_bytes(b'\x89MCAP0\r\n\x01')
    with pytest.raises(BagReadError, match='header'):
        recover(tmp_path / 'empty')
