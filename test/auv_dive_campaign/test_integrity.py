"""Campaign integrity: checksums, bounds, lazy tasks, bit-identical resume, orphan workers."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import psutil
import pytest

from auv_dive_campaign import storage
from auv_dive_campaign.backends import DaskBackend, InlineBackend, dashboard_address
from auv_dive_campaign.cli import main
from auv_dive_campaign.errors import CampaignConfigError, StorageError
from auv_dive_campaign.runner import run_campaign
from auv_dive_campaign.spec import load_campaign

from .test_batched import _campaign as real_campaign

VOLATILE = ('worker', 'wall_time_s', 'attempts')


def stable(table) -> dict:
    """Columns that do not depend on where/when a run ran; floats as exact hex (NaN too)."""
    def exact(v):
        return v.hex() if isinstance(v, float) else v
    return {c: [exact(v) for v in table.column(c).to_pylist()]
            for c in table.column_names if c not in VOLATILE}


class TwoWorkerInline(InlineBackend):
    """Inline execution that sizes batches like a pool of two workers."""

    n_workers = 2


def _done_campaign(synth_campaign, out: Path) -> Path:
    spec = load_campaign(synth_campaign(draws=6))
    run_campaign(spec, out, InlineBackend(), batch_size=4, progress=False)
    return out


def test_every_part_has_a_checksum_in_the_ledger(synth_campaign, tmp_path: Path) -> None:
    out = _done_campaign(synth_campaign, tmp_path / 'o')
    ledger = storage.read_ledger(out)
    parts = storage.part_files(out)
    assert len(parts) == 3 and sorted(ledger) == sorted(p.name for p in parts)
    import hashlib
    for p in parts:
        assert ledger[p.name]['sha256'] == hashlib.sha256(p.read_bytes()).hexdigest()
    assert storage.read_manifest(out)['parts_ledger'] == storage.LEDGER


@pytest.mark.parametrize('damage', ['metric', 'truncate', 'foreign'])
def test_damaged_part_stops_resume_and_report(synth_campaign, tmp_path: Path, capsys,
                                              damage: str) -> None:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq
    path = synth_campaign(draws=6)
    out = _done_campaign(synth_campaign, tmp_path / 'o')
    part = storage.part_files(out)[1]
    if damage == 'metric':     # a well-formed part with one altered metric
        t = pq.read_table(part)
        col = t.column('rms_depth_error_m')
        t = t.set_column(t.column_names.index('rms_depth_error_m'), 'rms_depth_error_m',
                         pc.multiply(col, pa.scalar(1.0001)))
        pq.write_table(t, part)
    elif damage == 'truncate':
        part.write_bytes(part.read_bytes()[:200])
    else:
        (out / 'results' / 'part-99999999999999999999-1-0.parquet').write_bytes(
            part.read_bytes())
    for argv in (['run', str(path), '--out', str(out), '--no-progress'],
                 ['report', str(out), '--no-plot']):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and 'Traceback' not in err, err
        assert ('fails its checksum' in err) if damage != 'foreign' else (
            'has no checksum' in err)


def test_torn_ledger_line_is_ignored(synth_campaign, tmp_path: Path) -> None:
    out = _done_campaign(synth_campaign, tmp_path / 'o')
    with open(out / storage.LEDGER, 'ab') as fh:
        fh.write(b'{"part": "part-1.parq')          # died while appending
    assert storage.completed_runs(out) == set(range(12))


def test_large_campaign_starts_storing_at_once(synth_campaign, tmp_path: Path) -> None:
    spec = load_campaign(synth_campaign(draws=1_000_000))
    tracemalloc.start()
    t0 = time.perf_counter()
    s = run_campaign(spec, tmp_path / 'big', InlineBackend(), max_runs=4, progress=False)
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert s.total == 2_000_000 and 4 <= s.executed <= 32
    assert storage.completed_runs(tmp_path / 'big') == set(range(s.executed))
    assert peak < 20e6 and elapsed < 30.0, (peak, elapsed)   # nothing built up front


def test_resume_is_bit_identical_on_the_vectorised_path(tmp_path: Path) -> None:
    """Real batched closed loop (4 laws x 12 draws): interrupted + resumed == one go."""
    spec = load_campaign(real_campaign(tmp_path, draws=12, duration=3.0))
    run_campaign(spec, tmp_path / 'full', TwoWorkerInline(), progress=False)
    s1 = run_campaign(spec, tmp_path / 'part', TwoWorkerInline(), max_runs=20,
                      progress=False)
    assert 20 <= s1.executed < 48
    s2 = run_campaign(spec, tmp_path / 'part', TwoWorkerInline(), progress=False)
    assert s1.executed + s2.executed == 48
    full, part = storage.read_results(tmp_path / 'full'), storage.read_results(tmp_path / 'part')
    assert stable(full) == stable(part)       # exactly equal, every column, every run


def _children(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def test_kill_9_of_campaign_run_leaves_no_worker(synth_campaign, tmp_path: Path) -> None:
    slow = {'stiff': {'kp': 4.0, 'kd': 3.0, 'sleep_s': 0.5},
            'soft': {'kp': 1.0, 'kd': 1.5, 'sleep_s': 0.5}}
    path = synth_campaign(draws=40, controllers=slow)
    cmd = [sys.executable, '-m', 'auv_dive_campaign.cli', 'run', str(path), '--out',
           str(tmp_path / 'out'), '--workers', '2', '--batch-size', '2', '--no-progress']
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60.0
    workers: list[psutil.Process] = []
    while time.monotonic() < deadline and not storage.part_files(tmp_path / 'out'):
        time.sleep(0.05)
    workers = [c for c in _children(proc.pid) if 'python' in c.name().lower()]
    assert len(workers) >= 2, workers
    os.kill(proc.pid, signal.SIGKILL)      # the parent only, not its process group
    proc.wait()
    gone, alive = psutil.wait_procs(workers, timeout=15.0)
    for p in alive:         # never leave them running, even when the test fails
        p.kill()
    assert not alive, f'{len(alive)} worker(s) outlived their parent'


def test_dashboard_is_off_or_localhost() -> None:
    assert dashboard_address(None) is None
    assert dashboard_address('8787') == '127.0.0.1:8787'
    assert dashboard_address('0.0.0.0:8787') == '0.0.0.0:8787'   # explicit: the user's call
    with pytest.raises(CampaignConfigError, match='port or host:port'):
        dashboard_address('http://x')


def test_dask_local_cluster_listens_on_localhost_without_dashboard() -> None:
    with DaskBackend(workers=1, processes=True) as dask:
        assert dask._cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        procs = [psutil.Process()] + psutil.Process().children(recursive=True)
        listening = {c.laddr.ip for p in procs for c in p.net_connections('tcp')
                     if c.status == psutil.CONN_LISTEN}
        assert listening == {'127.0.0.1'}
        import urllib.request
        port = dask._cluster.scheduler.http_server.port
        with pytest.raises(Exception):   # no Bokeh dashboard page
            urllib.request.urlopen(f'http://127.0.0.1:{port}/status', timeout=5)


def test_validate_imports_no_user_code(synth_campaign, tmp_path: Path) -> None:
    """`python -m ... validate` in a directory with the named module never runs it."""
    import yaml
    path = synth_campaign()
    data = yaml.safe_load(path.read_text())
    data['run_function'] = 'evil:run'
    path.write_text(yaml.safe_dump(data))
    (tmp_path / 'evil.py').write_text('open("EXECUTED", "w").close()\ndef run(t): pass\n')
    env = dict(os.environ)
    base = [sys.executable, '-m', 'auv_dive_campaign.cli', 'validate', str(path)]
    res = subprocess.run(base, cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2 and 'not a registered run function' in res.stderr
    res = subprocess.run(base + ['--allow-module', 'evil'], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert 'was not imported' in res.stdout
    assert not (tmp_path / 'EXECUTED').exists()


def test_bad_parquet_outside_ledger_is_one_line(synth_campaign, tmp_path: Path) -> None:
    out = _done_campaign(synth_campaign, tmp_path / 'o')
    with pytest.raises(StorageError, match='has no checksum'):
        (out / 'results' / 'part-0-0-0.parquet').write_bytes(b'PAR1 not parquet')
        storage.read_results(out)
