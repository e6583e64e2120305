"""
Executing a campaign: tasks, batches, crash handling and resume.

A run is one (draw, controller) pair; run ``k = draw_index * n_controllers + c``. Runs
are grouped into batches (all controllers of consecutive draws), each batch is one job
on the backend, and each finished batch is written as one Parquet part before the next
result is awaited. Tasks are made lazily, batch by batch, so a campaign of any size
starts storing at once in bounded memory.

The batch layout is fixed when a campaign first runs and kept in its manifest
(``batch_size``): batch ``b`` is always runs ``[b * size, (b + 1) * size)``, and
``max_runs`` stops at a batch boundary. A resume therefore runs every run in the same
batch as an uninterrupted campaign, so a vectorised run function gives bit-identical
results (only a batch interrupted by a worker crash is re-run run by run). A resume
skips every run already stored.

Inside a worker every run is isolated: an exception becomes a row with status
``error`` and the message; a run the run function reports as ``diverged`` is stored as
such with its seed. A worker process that dies (``os._exit``, segfault) breaks only the
batches in flight: their runs are retried one at a time, and a run that kills its
worker ``max_attempts`` times is stored with status ``crashed``.
"""
from __future__ import annotations

import os
import socket
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from tqdm import tqdm

from . import storage
from .backends import LocalBackend
from .sampling import draw
from .spec import CampaignSpec, load_run_function


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs: plain data, picklable, independent of the campaign object."""

    run_index: int
    draw_index: int
    controller: str
    controller_file: str
    seed: int
    draw: dict[str, float]
    scenario_file: str | None
    scenario_overrides: dict[str, Any]
    max_depth_error: float | None
    run_function: str


@dataclass
class RunOutcome:
    """What a run function returns: status ``ok`` or ``diverged``, scalar metrics, a note."""

    status: str = 'ok'
    metrics: dict[str, float] = field(default_factory=dict)
    message: str = ''


@dataclass
class CampaignSummary:
    """Counts of one runner invocation."""

    total: int
    already_done: int
    executed: int
    by_status: dict[str, int]
    wall_time_s: float
    out_dir: str

    @property
    def runs_per_minute(self) -> float:
        """Runs executed per wall-clock minute in this invocation."""
        return 60.0 * self.executed / self.wall_time_s if self.wall_time_s > 0 else 0.0


def task_for(spec: CampaignSpec, run_index: int) -> RunTask:
    """Return run ``run_index`` of a campaign (its draw is computed here, lazily)."""
    n_c = len(spec.controllers)
    d = draw(spec, run_index // n_c)
    name, path = spec.controllers[run_index % n_c]
    return RunTask(run_index=run_index, draw_index=d.index, controller=name,
                   controller_file=path, seed=d.seed, draw=d.values,
                   scenario_file=spec.scenario_file,
                   scenario_overrides=dict(spec.scenario_overrides),
                   max_depth_error=spec.max_depth_error, run_function=spec.run_function)


def iter_tasks(spec: CampaignSpec) -> Iterator[RunTask]:
    """Every run of a campaign, lazily, in run-index order (same draw for every controller)."""
    for i in range(spec.n_runs):
        yield task_for(spec, i)


def make_tasks(spec: CampaignSpec) -> list[RunTask]:
    """Every run of a campaign as a list (small campaigns, tests); see `iter_tasks`."""
    return list(iter_tasks(spec))


def _base_row(task: RunTask, attempts: int = 1) -> dict[str, Any]:
    row: dict[str, Any] = {'run_index': task.run_index, 'draw_index': task.draw_index,
                           'controller': task.controller, 'seed': task.seed,
                           'attempts': attempts,
                           'worker': f'{socket.gethostname()}:{os.getpid()}'}
    row.update({f'draw.{k}': v for k, v in task.draw.items()})
    return row


def _outcome_row(task: RunTask, outcome: Any, wall: float) -> dict[str, Any]:
    if isinstance(outcome, RunOutcome):
        status, metrics, message = outcome.status, outcome.metrics, outcome.message
    elif isinstance(outcome, Mapping):
        status, metrics, message = 'ok', dict(outcome), ''
    else:
        msg = f'run function returned {type(outcome).__name__}, expected RunOutcome or dict'
        raise TypeError(msg)
    if status not in ('ok', 'diverged'):
        msg = f'run function returned status {status!r}, expected ok or diverged'
        raise ValueError(msg)
    row = _base_row(task)
    for k in metrics:
        if k in storage.BASE_COLUMNS or k.startswith('draw.'):
            msg = f'metric name {k!r} collides with a result column'
            raise ValueError(msg)
    row.update({k: float(v) for k, v in metrics.items()})
    row.update(status=status, message=message, wall_time_s=wall)
    return row


def _error_row(task: RunTask, exc: BaseException, wall: float,
               status: str = 'error', attempts: int = 1) -> dict[str, Any]:
    row = _base_row(task, attempts)
    last = traceback.format_exception_only(type(exc), exc)[-1].strip()
    row.update(status=status, message=last, wall_time_s=wall)
    return row


def execute_batch(tasks: Sequence[RunTask]) -> list[dict[str, Any]]:
    """
    Run a batch in this process; every run gives one row, whatever happens in it.

    A run function marked ``batched = True`` receives the whole batch (and must return one
    outcome per task); if it raises, the batch is retried run by run.
    """
    fns: dict[str, Callable[..., Any]] = {}
    rows: list[dict[str, Any]] = []
    pending = list(tasks)
    by_fn: dict[str, list[RunTask]] = {}
    for t in pending:
        by_fn.setdefault(t.run_function, []).append(t)
    for ref, group in by_fn.items():
        try:
            fns[ref] = load_run_function(ref)
        except Exception as exc:  # noqa: BLE001 - stored as an error row
            rows.extend(_error_row(t, exc, 0.0) for t in group)
            continue
        fn = fns[ref]
        if getattr(fn, 'batched', False) and len(group) > 1:
            t0 = time.perf_counter()
            try:
                outcomes = list(fn(group))
                if len(outcomes) != len(group):
                    msg = f'batched run function gave {len(outcomes)} outcomes for {len(group)}'
                    raise ValueError(msg)
                wall = (time.perf_counter() - t0) / len(group)
                rows.extend(_outcome_row(t, o, wall) for t, o in zip(group, outcomes))
                continue
            except Exception:  # noqa: BLE001 - fall back to one run at a time
                pass
        for t in group:
            t0 = time.perf_counter()
            try:
                out = fn([t])[0] if getattr(fn, 'batched', False) else fn(t)
                rows.append(_outcome_row(t, out, time.perf_counter() - t0))
            except Exception as exc:  # noqa: BLE001 - stored as an error row
                rows.append(_error_row(t, exc, time.perf_counter() - t0))
    order = {t.run_index: i for i, t in enumerate(tasks)}
    return sorted(rows, key=lambda r: order[r['run_index']])


def default_batch_size(n_runs: int, n_workers: int, n_controllers: int,
                       batched: bool = False) -> int:
    """
    Return the runs per batch, in whole draws.

    About 4 batches per worker and at most 8 draws a batch; a vectorised (``batched``)
    run function gets about 1 batch per worker and up to about 256 vehicles (runs) a
    batch: its cost per control step hardly grows with the batch size up to there (numpy
    call overhead), and a 600 s batch of 256 logs about 1.2 GB.
    """
    per, cap = (1, max(1, 256 // max(1, n_controllers))) if batched else (4, 8)
    draws_per_batch = max(1, min(cap, n_runs // max(1, per * n_workers * n_controllers)))
    return draws_per_batch * n_controllers


def _batches(spec: CampaignSpec, size: int, done: set[int],
             limit: int | None) -> Iterator[list[RunTask]]:
    """Yield the batches still to run, lazily: aligned ranges of ``size`` runs minus ``done``.

    With ``limit``, stop after the batch that brings the new runs to ``limit`` or more.
    """
    started = 0
    for lo in range(0, spec.n_runs, size):
        if limit is not None and started >= limit:
            return
        batch = [task_for(spec, i) for i in range(lo, min(lo + size, spec.n_runs))
                 if i not in done]
        if batch:
            started += len(batch)
            yield batch


def _layout(out_dir: str | Path, manifest: Mapping[str, Any], spec: CampaignSpec,
            backend: Any, batch_size: int | None, n_todo: int) -> int:
    """Batch size: explicit, else the campaign file's, else the manifest's, else new."""
    size = batch_size or spec.batch_size or manifest.get('batch_size')
    if not (isinstance(size, int) and size > 0):
        size = default_batch_size(
            n_todo, backend.n_workers, len(spec.controllers),
            getattr(load_run_function(spec.run_function), 'batched', False))
    if manifest.get('batch_size') is None:
        storage.update_manifest(out_dir, batch_size=size)
    return size


def run_campaign(spec: CampaignSpec, out_dir: str | Path, backend: Any = None, *,
                 batch_size: int | None = None, max_runs: int | None = None,
                 max_attempts: int = 2, progress: bool = True) -> CampaignSummary:
    """
    Execute (or resume) a campaign into ``out_dir``; return counts.

    ``backend`` defaults to a `LocalBackend` on every core (closed on return when made
    here). ``max_runs`` stops after the batch that reaches that many new runs (the rest
    is left for a resume). ``batch_size`` overrides the layout kept in the manifest
    (then a vectorised run function may round differently from the first invocation).
    """
    t_start = time.perf_counter()
    manifest = storage.prepare(out_dir, spec)
    storage.remove_leftovers(out_dir)
    done = {i for i in storage.completed_runs(out_dir) if 0 <= i < spec.n_runs}
    own_backend = backend is None
    if own_backend:
        backend = LocalBackend()
    metadata = {'campaign': spec.name, 'campaign_sha256': spec.digest(),
                'package_version': storage.package_version(),
                'manifest_package_version': manifest.get('package_version', 'unknown')}
    counts: dict[str, int] = {s: 0 for s in storage.STATUSES}
    bar = _progress(spec.n_runs, len(done), progress)
    try:
        size = _layout(out_dir, manifest, spec, backend, batch_size,
                       spec.n_runs - len(done))
        limit = None if max_runs is None else max(0, max_runs)
        for rows in _execute(backend, _batches(spec, size, done, limit), max_attempts):
            storage.write_part(out_dir, rows, metadata)
            for r in rows:
                counts[r['status']] = counts.get(r['status'], 0) + 1
            bar.update(len(rows))
            bar.set_postfix({k: v for k, v in counts.items() if v and k != 'ok'})
    finally:
        bar.close()
        if own_backend:
            backend.close()
    return CampaignSummary(total=spec.n_runs, already_done=len(done),
                           executed=sum(counts.values()), by_status=counts,
                           wall_time_s=time.perf_counter() - t_start, out_dir=str(out_dir))


def _progress(total: int, initial: int, enabled: bool) -> Any:
    return tqdm(total=total, initial=initial, unit='run', disable=not enabled,
                dynamic_ncols=True, smoothing=0.1)


def _execute(backend: Any, batches: Iterable[list[RunTask]],
             max_attempts: int) -> Iterable[list[dict[str, Any]]]:
    """Yield the rows of each finished batch; isolate and retry runs of crashed workers."""
    queue = iter(batches)     # pulled lazily: at most `window` batches exist at once
    pending: list[RunTask] | None = next(queue, None)
    suspects: deque[RunTask] = deque()
    attempts: dict[int, int] = {}
    in_flight: dict[Any, list[RunTask]] = {}
    window = max(1, 2 * backend.n_workers)
    while pending is not None or suspects or in_flight:
        if suspects:
            # After a crash: drain, then run the suspects alone, one at a time.
            if not in_flight:
                task = suspects.popleft()
                in_flight[backend.submit(execute_batch, [task])] = [task]
        else:
            while pending is not None and len(in_flight) < window:
                in_flight[backend.submit(execute_batch, pending)] = pending
                pending = next(queue, None)
        for fut in backend.wait_first(list(in_flight)):
            batch = in_flight.pop(fut)
            try:
                rows = fut.result()
            except BaseException as exc:  # noqa: BLE001 - classified below
                if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                    raise
                if not backend.is_crash(exc):
                    yield [_error_row(t, exc, 0.0) for t in batch]
                    continue
                backend.recover()
                for t in batch:
                    attempts[t.run_index] = attempts.get(t.run_index, 0) + 1
                    if len(batch) == 1 and attempts[t.run_index] >= max_attempts:
                        yield [_error_row(t, exc, 0.0, 'crashed', attempts[t.run_index])]
                    else:
                        suspects.append(t)
                continue
            for r in rows:
                r['attempts'] = attempts.get(r['run_index'], 0) + 1
            yield rows
