"""
Campaign output directory: inputs, manifest and results as Parquet part files.

Layout of ``OUT/``::

    manifest.json              campaign name, digest, package/library versions, inputs,
                               batch layout
    manifest-parts.jsonl       the manifest's part ledger: one JSON line per part file
                               (name, sha256, rows, bytes), appended as parts are written
    inputs/campaign.yaml       the campaign file exactly as given
    inputs/<name>.yaml         copies of the controller params and scenario files
    results/part-*.parquet     one row per finished run, one file per finished batch

A part file is written to a hidden temporary name and fsynced; its SHA-256 is appended
to the ledger (fsynced), then it is atomically renamed, so a process that dies loses at
most the batches still running, and every part file has a checksum. A resume and a
report verify every part against the ledger first: a part that was altered, truncated
or is not in the ledger stops them with a one-line `StorageError` naming the file.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import StorageError
from .spec import CampaignSpec

RESULTS = 'results'
INPUTS = 'inputs'
MANIFEST = 'manifest.json'
LEDGER = 'manifest-parts.jsonl'
INT_COLUMNS = ('run_index', 'draw_index', 'seed', 'attempts')
STR_COLUMNS = ('controller', 'status', 'message', 'worker')
#: Columns every row has, in this order; then ``draw.*``, then the metrics.
BASE_COLUMNS = ('run_index', 'draw_index', 'controller', 'seed', 'status', 'message',
                'attempts', 'wall_time_s', 'worker')
STATUSES = ('ok', 'diverged', 'error', 'crashed')


def package_version() -> str:
    """Installed version of the ``auv_dive`` distribution ('unknown' when not installed)."""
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
        'parts_ledger': LEDGER,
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
        manifest = json.loads(path.read_text(encoding='utf8'))
    except (OSError, ValueError, RecursionError) as exc:
        what = getattr(exc, 'strerror', None) or exc
        msg = f'cannot read campaign manifest {str(path)!r}: {what}'
        raise StorageError(msg) from exc
    if not isinstance(manifest, dict):
        msg = f'campaign manifest {str(path)!r} is not a JSON object'
        raise StorageError(msg)
    return manifest


def update_manifest(out_dir: str | Path, **entries: Any) -> dict[str, Any]:
    """Add ``entries`` to ``manifest.json`` (atomic rewrite); return the new manifest."""
    manifest = read_manifest(out_dir)
    manifest.update(entries)
    _write_atomic(Path(out_dir) / MANIFEST, json.dumps(manifest, indent=2).encode())
    return manifest


def read_ledger(out_dir: str | Path) -> dict[str, dict[str, Any]]:
    """Return the part ledger: part file name -> entry (sha256, rows, bytes).

    A torn last line (the process died while appending it) is ignored: the rename of
    its part comes after the append, so that part does not exist.
    """
    path = Path(out_dir) / LEDGER
    try:
        lines = path.read_bytes().split(b'\n')
    except FileNotFoundError:
        return {}
    except OSError as exc:
        msg = f'cannot read the part ledger {str(path)!r}: {exc.strerror or exc}'
        raise StorageError(msg) from exc
    out: dict[str, dict[str, Any]] = {}
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
            name = entry['part']
            if not isinstance(name, str) or not isinstance(entry.get('sha256'), str):
                raise TypeError(name)
        except (ValueError, KeyError, TypeError, RecursionError) as exc:
            if i == len(lines) - 1 or (i == len(lines) - 2 and not lines[-1].strip()):
                continue       # torn last line
            msg = f'part ledger {str(path)!r} line {i + 1} is corrupt'
            raise StorageError(msg) from exc
        out[name] = entry
    return out


def _append_ledger(out_dir: Path, entry: Mapping[str, Any]) -> None:
    path = out_dir / LEDGER
    with open(path, 'ab') as fh:
        fh.write(json.dumps(dict(entry), sort_keys=True).encode() + b'\n')
        fh.flush()
        os.fsync(fh.fileno())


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
    """Write finished runs as a new part file (checksum in the ledger, atomic rename)."""
    table = rows_to_table(rows, metadata)
    out = Path(out_dir)
    results = out / RESULTS
    name = f'part-{time.time_ns():020d}-{os.getpid()}-{table.column("run_index")[0]}.parquet'
    final = results / name
    tmp = results / f'.{name}.tmp'
    pq.write_table(table, tmp)
    with open(tmp, 'rb+') as fh:
        os.fsync(fh.fileno())
    _append_ledger(out, {'part': name, 'sha256': _sha256(tmp), 'rows': table.num_rows,
                         'bytes': tmp.stat().st_size})
    os.replace(tmp, final)
    _fsync_dir(results)
    return final


def verified_parts(out_dir: str | Path) -> list[Path]:
    """Finished part files, each checked against its ledger SHA-256.

    Raises:
        StorageError: a part is not in the ledger or its checksum differs (altered,
            truncated or foreign file), naming the file.
    """
    ledger = read_ledger(out_dir)
    parts = part_files(out_dir)
    for p in parts:
        entry = ledger.get(p.name)
        if entry is None:
            msg = (f'result part {str(p)!r} has no checksum in {LEDGER} (not written by '
                   f'this campaign run); move it away to re-run its runs')
            raise StorageError(msg)
        try:
            digest = _sha256(p)
        except OSError as exc:
            msg = f'cannot read result part {str(p)!r}: {exc.strerror or exc}'
            raise StorageError(msg) from exc
        if digest != entry['sha256']:
            msg = (f'result part {str(p)!r} fails its checksum (sha256 {digest[:12]}..., '
                   f'recorded {str(entry["sha256"])[:12]}...): altered or corrupt; '
                   f'move it away to re-run its runs')
            raise StorageError(msg)
    return parts


def _read_part(p: Path, columns: list[str] | None = None) -> pa.Table:
    try:
        return pq.read_table(p, columns=columns)
    except (OSError, pa.ArrowException, ValueError) as exc:
        what = ' '.join(str(exc).split())[:200]
        msg = f'unreadable result part {str(p)!r}: {what}'
        raise StorageError(msg) from exc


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
    """Read every finished run, one row per run index (first written wins), sorted.

    Every part is verified against the ledger first (`verified_parts`).
    """
    parts = verified_parts(out_dir)
    if not parts:
        return rows_to_table([])
    tables = [_read_part(p) for p in parts]
    try:
        table = pa.concat_tables(tables, promote_options='default')
    except (pa.ArrowException, ValueError) as exc:
        msg = f'result parts of {str(out_dir)!r} do not fit together: {exc}'
        raise StorageError(msg) from exc
    seen: set[int] = set()
    keep = []
    for i, idx in enumerate(table.column('run_index').to_pylist()):
        if idx not in seen:
            seen.add(idx)
            keep.append(i)
    table = table.take(pa.array(keep, type=pa.int64()))
    return table.sort_by('run_index')


def completed_runs(out_dir: str | Path) -> set[int]:
    """Run indices already stored (parts verified, see `verified_parts`)."""
    indices: set[int] = set()
    for p in verified_parts(out_dir):
        indices.update(_read_part(p, ['run_index']).column(0).to_pylist())
    return indices
