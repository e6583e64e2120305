"""
Campaign output directory: inputs, manifest and results as Parquet part files.

Layout of ``OUT/``::

    manifest.json              campaign name, digest, package/library versions, inputs
    inputs/campaign.yaml       the campaign file exactly as given
    inputs/<name>.yaml         copies of the controller params and scenario files
    results/part-*.parquet     one row per finished run, one file per finished batch

A part file is written to a hidden temporary name, fsynced and atomically renamed, so a
process that dies loses at most the batches still running; a resume reads every part
and skips the runs found there.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import time
from pathlib import Path
from typing import Any, Iterable, Mapping

import pyarrow as pa
import pyarrow.parquet as pq

from .errors import StorageError
from .spec import CampaignSpec

RESULTS = 'results'
INPUTS = 'inputs'
MANIFEST = 'manifest.json'
INT_COLUMNS = ('run_index', 'draw_index', 'seed', 'attempts')
STR_COLUMNS = ('controller', 'status', 'message', 'worker')
#: Columns every row has, in this order; then ``draw.*``, then the metrics.
BASE_COLUMNS = ('run_index', 'draw_index', 'controller', 'seed', 'status', 'message',
                'attempts', 'wall_time_s', 'worker')
STATUSES = ('ok', 'diverged', 'error', 'crashed')


def package_version() -> str:
    """Installed version of the ``auv_dive`` distribution ('unknown' when not installed)."""
    from importlib import metadata
    try:
        return metadata.version('auv_dive')
    except metadata.PackageNotFoundError:
        return 'unknown'


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    with open(tmp, 'wb') as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def manifest_for(spec: CampaignSpec) -> dict[str, Any]:
    """Return the reproducibility manifest of a campaign."""
    import numpy
    inputs = {}
    for name, path in spec.controllers:
        inputs[f'controller.{name}'] = {'path': path, 'sha256': _sha256(Path(path))}
    if spec.scenario_file:
        inputs['scenario'] = {'path': spec.scenario_file,
                              'sha256': _sha256(Path(spec.scenario_file))}
    return {
        'campaign': spec.name,
        'campaign_sha256': spec.digest(),
        'campaign_file': spec.source_path,
        'draws': spec.draws,
        'seed': spec.seed,
        'controllers': list(spec.controller_names),
        'n_runs': spec.n_runs,
        'run_function': spec.run_function,
        'package': 'auv_dive',
        'package_version': package_version(),
        'python': platform.python_version(),
        'numpy': numpy.__version__,
        'pyarrow': pa.__version__,
        'platform': platform.platform(),
        'created_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
        'inputs': inputs,
    }


def prepare(out_dir: str | Path, spec: CampaignSpec) -> dict[str, Any]:
    """
    Create (or re-open for resume) a campaign output directory; return its manifest.

    Raises `StorageError` when the directory already holds a different campaign.
    """
    out = Path(out_dir)
    manifest_path = out / MANIFEST
    if manifest_path.exists():
        manifest = read_manifest(out)
        if manifest.get('campaign_sha256') != spec.digest():
            msg = (f'{str(out)!r} holds campaign {manifest.get("campaign")!r} with a different '
                   f'campaign file; use a new --out directory to run this one')
            raise StorageError(msg)
        (out / RESULTS).mkdir(exist_ok=True)
        return manifest
    if out.exists() and any(out.iterdir()):
        msg = f'{str(out)!r} exists, is not empty and holds no campaign {MANIFEST}'
        raise StorageError(msg)
    (out / RESULTS).mkdir(parents=True, exist_ok=True)
    (out / INPUTS).mkdir(exist_ok=True)
    _write_atomic(out / INPUTS / 'campaign.yaml', spec.source_text.encode())
    for name, path in spec.controllers:
        shutil.copyfile(path, out / INPUTS / f'controller_{name}{Path(path).suffix}')
    if spec.scenario_file:
        shutil.copyfile(spec.scenario_file,
                        out / INPUTS / f'scenario{Path(spec.scenario_file).suffix}')
    manifest = manifest_for(spec)
    _write_atomic(manifest_path, json.dumps(manifest, indent=2).encode())
    return manifest


def read_manifest(out_dir: str | Path) -> dict[str, Any]:
    """Read ``manifest.json`` of an output directory."""
    path = Path(out_dir) / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        msg = f'cannot read campaign manifest {str(path)!r}: {exc}'
        raise StorageError(msg) from exc


def _column(name: str, values: list[Any]) -> pa.Array:
    if name in INT_COLUMNS:
        return pa.array(values, type=pa.int64())
    if name in STR_COLUMNS:
        return pa.array([None if v is None else str(v) for v in values], type=pa.string())
    return pa.array([None if v is None else float(v) for v in values], type=pa.float64())


def rows_to_table(rows: Iterable[Mapping[str, Any]],
                  metadata: Mapping[str, str] | None = None) -> pa.Table:
    """Build a table from run rows (missing entries become nulls; numbers become float64)."""
    rows = list(rows)
    names: list[str] = [c for c in BASE_COLUMNS]
    for row in rows:
        names.extend(k for k in row if k not in names)
    draw_cols = [n for n in names if n.startswith('draw.')]
    other = [n for n in names if n not in BASE_COLUMNS and n not in draw_cols]
    ordered = list(BASE_COLUMNS) + draw_cols + other
    arrays = [_column(n, [row.get(n) for row in rows]) for n in ordered]
    table = pa.Table.from_arrays(arrays, names=ordered)
    if metadata:
        table = table.replace_schema_metadata({k: str(v) for k, v in metadata.items()})
    return table


def write_part(out_dir: str | Path, rows: Iterable[Mapping[str, Any]],
               metadata: Mapping[str, str] | None = None) -> Path:
    """Write finished runs as a new part file (atomic rename); return its path."""
    table = rows_to_table(rows, metadata)
    results = Path(out_dir) / RESULTS
    name = f'part-{time.time_ns():020d}-{os.getpid()}-{table.column("run_index")[0]}.parquet'
    final = results / name
    tmp = results / f'.{name}.tmp'
    pq.write_table(table, tmp)
    with open(tmp, 'rb+') as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, final)
    _fsync_dir(results)
    return final


def part_files(out_dir: str | Path) -> list[Path]:
    """Finished part files in write order (temporary leftovers are ignored)."""
    return sorted((Path(out_dir) / RESULTS).glob('part-*.parquet'))


def remove_leftovers(out_dir: str | Path) -> int:
    """Delete temporary part files left by a process that died; return how many."""
    n = 0
    for tmp in (Path(out_dir) / RESULTS).glob('.part-*.tmp'):
        tmp.unlink(missing_ok=True)
        n += 1
    return n


def read_results(out_dir: str | Path) -> pa.Table:
    """Read every finished run, one row per run index (first written wins), sorted."""
    parts = part_files(out_dir)
    if not parts:
        return rows_to_table([])
    tables = []
    for p in parts:
        try:
            tables.append(pq.read_table(p))
        except (OSError, pa.ArrowInvalid) as exc:
            msg = f'unreadable result part {str(p)!r}: {exc}'
            raise StorageError(msg) from exc
    table = pa.concat_tables(tables, promote_options='default')
    seen: set[int] = set()
    keep = []
    for i, idx in enumerate(table.column('run_index').to_pylist()):
        if idx not in seen:
            seen.add(idx)
            keep.append(i)
    table = table.take(pa.array(keep, type=pa.int64()))
    return table.sort_by('run_index')


def completed_runs(out_dir: str | Path) -> set[int]:
    """Run indices already stored."""
    indices: set[int] = set()
    for p in part_files(out_dir):
        indices.update(pq.read_table(p, columns=['run_index']).column(0).to_pylist())
    return indices
