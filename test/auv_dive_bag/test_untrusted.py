"""Damaged and hostile bags: recover skips a corrupt chunk, info --check, confinement,
malformed metadata.yaml, type names that are not message packages, bag info | head."""
from __future__ import annotations

import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from auv_dive_bag.cli import main
from auv_dive_bag.errors import BagError, BagReadError
from auv_dive_bag.msgdefs import message_class, typestore
from auv_dive_bag.reader import open_bag
from auv_dive_bag.recover import recover

from .conftest import write_bag


def _chunks(mcap: Path) -> list[tuple[int, int]]:
    with open(mcap, 'rb') as f:
        idx = make_reader(f).get_summary().chunk_indexes
    return [(c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in idx]


def _corrupt(src: Path, dst: Path, chunk: int, keep_summary: bool = True) -> int:
    """Copy a bag, 64 bytes of garbage in chunk ``chunk``; return the chunk's odom count."""
    shutil.copytree(src, dst)
    mcap = next(dst.glob('*.mcap'))
    chunks = _chunks(mcap)
    data = bytearray(mcap.read_bytes())
    mid = (chunks[chunk][0] + chunks[chunk][1]) // 2
    data[mid:mid + 64] = bytes(range(64))
    if not keep_summary:
        data = data[:chunks[-1][1]]
        (dst / 'metadata.yaml').unlink()
    mcap.write_bytes(bytes(data))
    with open(src / f'{src.name}_0.mcap', 'rb') as f:
        reader = make_reader(f)
        c = reader.get_summary().chunk_indexes[chunk]
    return c


@pytest.mark.parametrize('keep_summary', [True, False])
def test_recover_skips_only_the_corrupt_chunk(tmp_path: Path, keep_summary: bool) -> None:
    write_bag(tmp_path / 'src', n=2000, chunk_size=4096)
    _corrupt(tmp_path / 'src', tmp_path / 'bad', 5, keep_summary)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        res = recover(tmp_path / 'bad', output=tmp_path / 'fixed')
    assert len(res.damaged) == 1 and 'corrupt record' in res.damaged[0][2]
    with AnyReader([tmp_path / 'fixed'], default_typestore=typestore()) as reader:
        xs = [reader.deserialize(raw, c.msgtype).pose.pose.position.x
              for c, _, raw in reader.messages() if c.topic == '/odom']
    lost = 2000 - len(xs)
    assert 0 < lost < 60                   # one 4 kB chunk of Odometry, no more
    assert xs == sorted(xs) and xs[0] == 0.0 and xs[-1] == 1999.0
    assert res.topics['/odom'] == len(xs)
    assert open_bag(tmp_path / 'fixed', strict=True).run_config['scenario'] == 'unit-test'


def test_info_check_reports_damage(tmp_path: Path, small_bag: Path, capsys) -> None:
    assert main(['info', '--check', str(small_bag)]) == 0
    assert 'check:      OK, 300 messages' in capsys.readouterr().out
    _corrupt(small_bag, tmp_path / 'bad', 2)
    assert main(['info', '--check', str(tmp_path / 'bad')]) == 1
    out = capsys.readouterr().out
    assert 'DAMAGED' in out and 'CRC mismatch' in out
    chunks = _chunks(tmp_path / 'bad' / 'small_0.mcap')
    assert f'bytes {chunks[2][0]}-{chunks[3][0]}' in out


def test_refused_recovery_leaves_nothing(tmp_path: Path) -> None:
    w = write_bag(tmp_path / 'run', n=100, chunk_size=1024, close=False)
    w.flush()
    (tmp_path / 'run' / 'run_0.mcap.unfinished').write_bytes(b'x')
    with pytest.raises(BagError, match='earlier recovery'):
        recover(tmp_path / 'run')
    assert not (tmp_path / 'run.recovering').exists()
    (tmp_path / 'run' / 'run_0.mcap.unfinished').unlink()
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk_0.mcap').write_bytes(b'\x89MCAP0\r\n\x01\x00')
    with pytest.raises(BagReadError):
        recover(tmp_path / 'junk')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['junk', 'run']
    w._file.close()


@pytest.mark.parametrize('name', ['../victim/victim.mcap', '/tmp/x.mcap', 'a/../../v.mcap'])
def test_files_outside_the_bag_are_refused(tmp_path: Path, small_bag: Path,
                                           name: str) -> None:
    victim = tmp_path / 'victim'
    victim.mkdir()
    shutil.copy(small_bag / 'small_0.mcap', victim / 'victim.mcap')
    meta_path = small_bag / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    meta['rosbag2_bagfile_information']['relative_file_paths'] = [name]
    meta_path.write_text(yaml.safe_dump(meta))
    (small_bag / 'small_0.mcap').unlink()
    with pytest.raises(BagReadError, match='refused'):
        open_bag(small_bag)
    with pytest.raises(BagReadError, match='refused'):
        recover(small_bag)
    assert (victim / 'victim.mcap').exists()
    assert not (victim / 'victim.mcap.unfinished').exists()


def test_every_truncation_of_metadata_yaml_is_one_line(tmp_path: Path, small_bag: Path,
                                                       capsys) -> None:
    text = (small_bag / 'metadata.yaml').read_bytes()
    for cut in range(0, len(text), max(1, len(text) // 77)):
        (small_bag / 'metadata.yaml').write_bytes(text[:cut])
        code = main(['info', str(small_bag)])
        out = capsys.readouterr()
        assert code in (0, 2), cut
        if code == 2:
            assert out.err.count('\n') == 1 and 'Traceback' not in out.err, (cut, out.err)
    (small_bag / 'metadata.yaml').write_bytes(b'\xff\xfe garbage')
    assert main(['info', str(small_bag)]) == 2
    assert capsys.readouterr().err.count('\n') == 1


def test_schema_of_no_message_package_is_not_imported(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="'this' is not a known message package"):
        message_class('this/msg/Zen')
    for bad in ('os/msg/System', '../x/msg/Y', 'nav_msgs/srv/Odometry', 'x'):
        with pytest.raises(BagError):
            message_class(bad)
    assert 'this' not in sys.modules
    assert message_class('nav_msgs/msg/Odometry').__name__ == 'Odometry'


def test_bag_info_into_a_closed_pipe(small_bag: Path) -> None:
    cmd = f'{sys.executable} -m auv_dive_bag.cli info {small_bag} | head -1'
    res = subprocess.run(['bash', '-c', cmd], capture_output=True, text=True, timeout=120)
    assert res.stdout.startswith('bag:') and 'Traceback' not in res.stderr, res.stderr
