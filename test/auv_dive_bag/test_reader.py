"""Reader: truncated bags (header, mid-chunk, before footer) and missing topics."""
from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import pytest

from auv_dive_bag.errors import BagReadError, MissingTopicsError, TruncatedBagError
from auv_dive_bag.reader import full_scan, open_bag

from .conftest import write_bag


def _chunk_offsets(mcap: Path) -> list[tuple[int, int]]:
    """(start, end) byte offsets of every chunk record, from the summary (second reader)."""
    from mcap.reader import make_reader
    with open(mcap, 'rb') as f:
        idx = make_reader(f).get_summary().chunk_indexes
    return [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in idx]


def _cut(src: Path, dst: Path, size: int) -> Path:
    dst.mkdir()
    data = (src / 'small_0.mcap').read_bytes()[:size]
    (dst / 'small_0.mcap').write_bytes(data)
    return dst


def _odom_count_before(src: Path, offset: int) -> int:
    """Odometry messages in the chunks that end before ``offset`` (via mcap's index)."""
    from mcap.reader import make_reader
    with open(src / 'small_0.mcap', 'rb') as f:
        reader = make_reader(f)
        chunks = reader.get_summary().chunk_indexes
        ch = next(c.id for c in reader.get_summary().channels.values() if c.topic == '/odom')
    n = 0
    with open(src / 'small_0.mcap', 'rb') as f:
        for c in chunks:
            if c.chunk_start_offset + c.chunk_length <= offset and ch in c.message_index_offsets:
                f.seek(c.message_index_offsets[ch])
                from mcap.stream_reader import StreamReader
                rec = next(iter(StreamReader(f, skip_magic=True).records))
                n += len(rec.records)
    return n


def test_finished_bag_reads_completely(small_bag: Path) -> None:
    bag = open_bag(small_bag, strict=True)
    assert bag.finished and not bag.truncated
    assert bag.message_count == 300
    assert [m.pose.pose.position.x for _, m in bag.decoded(['odom'])] == \
        [float(k) for k in range(200)]


@pytest.mark.parametrize('size', [0, 5, 8, 12, 20])
def test_cut_inside_magic_or_header_is_a_clear_error(small_bag: Path, tmp_path: Path,
                                                     size: int) -> None:
    cut = _cut(small_bag, tmp_path / 'cut', size)
    with pytest.raises(BagReadError, match='magic|header'):
        open_bag(cut)


def test_not_mcap_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / 'x').mkdir()
    (tmp_path / 'x' / 'x_0.mcap').write_bytes(b'SQLite format 3\x00' * 10)
    with pytest.raises(BagReadError, match='not an MCAP file'):
        open_bag(tmp_path / 'x')
    with pytest.raises(BagReadError, match='does not exist'):
        open_bag(tmp_path / 'missing')


@pytest.mark.parametrize('where', ['mid-first-chunk', 'mid-chunk', 'between-chunks',
                                   'before-footer', 'in-summary'])
def test_truncated_bag_gives_readable_prefix(small_bag: Path, tmp_path: Path,
                                             where: str) -> None:
    mcap = small_bag / 'small_0.mcap'
    chunks = _chunk_offsets(mcap)
    size = mcap.stat().st_size
    offset = {'mid-first-chunk': (chunks[0][0] + chunks[0][1]) // 2,
              'mid-chunk': (chunks[3][0] + chunks[3][1]) // 2,
              'between-chunks': chunks[4][0],
              'before-footer': size - 40,
              'in-summary': chunks[-1][1] + 200}[where]
    cut = _cut(small_bag, tmp_path / 'cut', offset)
    with pytest.warns(UserWarning, match='unfinished/truncated'):
        bag = open_bag(cut)
    assert bag.truncated and not bag.finished
    expected = 200 if where in ('before-footer', 'in-summary') else \
        _odom_count_before(small_bag, offset)
    xs = [m.pose.pose.position.x for _, m in bag.decoded(['/odom'])]
    assert xs == [float(k) for k in range(expected)]  # exactly the complete chunks, in order
    assert (bag.topics['/odom'].count if '/odom' in bag.topics else 0) == expected
    with pytest.raises(TruncatedBagError, match='bag recover'):
        open_bag(cut, strict=True)


@pytest.mark.parametrize('summary', [True, False])
def test_corrupt_chunk_is_skipped_rest_is_read(small_bag: Path, tmp_path: Path,
                                               summary: bool) -> None:
    """A damaged chunk costs only its own messages (found again via the index or a scan)."""
    mcap = small_bag / 'small_0.mcap'
    chunks = _chunk_offsets(mcap)
    data = bytearray(mcap.read_bytes())
    mid = (chunks[2][0] + chunks[2][1]) // 2
    data[mid:mid + 16] = b'\xff' * 16
    if not summary:
        data = data[:chunks[-1][1] + 40]     # the summary and footer are gone too
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'small_0.mcap').write_bytes(bytes(data))
    res = full_scan(tmp_path / 'bad' / 'small_0.mcap')
    assert [(a, b) for a, b, _ in res.damaged][:1] == [(chunks[2][0], chunks[3][0])]
    assert 'CRC mismatch' in res.damaged[0][2]
    lost = _odom_count_before(small_bag, chunks[3][0]) - _odom_count_before(
        small_bag, chunks[2][0])
    assert 0 < lost < 200 and res.counts[1] == 200 - lost
    # reading: warned, every message of the intact chunks, in order
    with pytest.warns(UserWarning, match='damaged'):   # at open (no summary) or read
        bag = open_bag(tmp_path / 'bad')
        xs = [m.pose.pose.position.x for _, m in bag.decoded(['odom'])]
    first = _odom_count_before(small_bag, chunks[2][0])
    assert xs == [float(k) for k in range(200) if not first <= k < first + lost]
    assert bag.truncated


def test_missing_topics_named(small_bag: Path) -> None:
    bag = open_bag(small_bag)
    with pytest.raises(MissingTopicsError, match=r'cmd/pitch_torque, sim/truth') as info:
        bag.require(['odom', 'cmd/pitch_torque', 'sim/truth'])
    assert info.value.missing == ['cmd/pitch_torque', 'sim/truth']
    assert bag.require(['odom']) == {'odom': '/odom'}


def test_bag_without_metadata_yaml_opens(small_bag: Path, tmp_path: Path) -> None:
    dst = tmp_path / 'nometa'
    shutil.copytree(small_bag, dst)
    (dst / 'metadata.yaml').unlink()
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        bag = open_bag(dst)  # finished MCAP: no warning even without metadata.yaml
    assert bag.message_count == 300 and bag.run_config['scenario'] == 'unit-test'


def test_unfinished_writer_leaves_readable_prefix(tmp_path: Path) -> None:
    w = write_bag(tmp_path / 'live', n=100, chunk_size=1024, close=False)
    with pytest.warns(UserWarning):
        bag = open_bag(tmp_path / 'live')
    n = bag.topics['/odom'].count
    assert 0 < n < 100  # full chunks are on disk, the open chunk is not
    w.close()
