"""Output directory: atomic part files, round trip, resume bookkeeping, reproducibility."""
from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from auv_dive_campaign import storage
from auv_dive_campaign.errors import StorageError
from auv_dive_campaign.spec import load_campaign


def _row(i: int, status: str = 'ok', **m: float) -> dict:
    return {'run_index': i, 'draw_index': i // 2, 'controller': 'ab'[i % 2], 'seed': 10 + i,
            'status': status, 'message': '', 'attempts': 1, 'wall_time_s': 0.1,
            'worker': 'h:1', 'draw.coef.gain': 1.0 + i / 10, **m}


def test_prepare_writes_inputs_and_manifest(synth_campaign, tmp_path: Path) -> None:
    spec = load_campaign(synth_campaign())
    out = tmp_path / 'out'
    manifest = storage.prepare(out, spec)
    assert (out / 'inputs' / 'campaign.yaml').read_text() == spec.source_text
    assert (out / 'inputs' / 'controller_soft.yaml').read_text() == \
        Path(dict(spec.controllers)['soft']).read_text()
    on_disk = json.loads((out / 'manifest.json').read_text())
    assert on_disk == manifest
    assert on_disk['package_version'] == storage.package_version() != ''
    assert on_disk['campaign_sha256'] == spec.digest()
    assert storage.prepare(out, spec)['created_utc'] == manifest['created_utc']  # re-open


def test_prepare_refuses_other_campaign(synth_campaign, tmp_path: Path) -> None:
    out = tmp_path / 'out'
    storage.prepare(out, load_campaign(synth_campaign(seed=1)))
    with pytest.raises(StorageError, match='different campaign file'):
        storage.prepare(out, load_campaign(synth_campaign(seed=2)))
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'x.txt').write_text('x')
    with pytest.raises(StorageError, match='not empty'):
        storage.prepare(junk, load_campaign(synth_campaign()))


def test_parts_round_trip_and_resume_set(synth_campaign, tmp_path: Path) -> None:
    out = tmp_path / 'out'
    storage.prepare(out, load_campaign(synth_campaign()))
    storage.write_part(out, [_row(2, rms=0.5), _row(3, 'error')], {'campaign': 'c'})
    p = storage.write_part(out, [_row(0, rms=0.1), _row(1, 'diverged', rms=9.0)])
    storage.write_part(out, [_row(0, rms=123.0)])  # a duplicate: the first written wins
    (out / 'results' / '.part-dead.parquet.tmp').write_bytes(b'half a file')
    assert storage.completed_runs(out) == {0, 1, 2, 3}
    t = storage.read_results(out)
    assert t.column('run_index').to_pylist() == [0, 1, 2, 3]
    assert t.column('rms').to_pylist() == [0.1, 9.0, 0.5, None]
    assert t.column('status').to_pylist() == ['ok', 'diverged', 'ok', 'error']
    assert t.column('seed').to_pylist() == [10, 11, 12, 13]
    assert str(t.schema.field('rms').type) == 'double'
    assert pq.read_table(p).schema.field('seed').type == 'int64'
    assert storage.remove_leftovers(out) == 1
    assert not list((out / 'results').glob('.*'))


def test_empty_results(synth_campaign, tmp_path: Path) -> None:
    out = tmp_path / 'out'
    storage.prepare(out, load_campaign(synth_campaign()))
    assert storage.read_results(out).num_rows == 0
    assert storage.completed_runs(out) == set()
