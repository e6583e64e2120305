"""
Batched closed loop: many drawn plants and their control laws stepped together.

``run(tasks)`` (``batched = True``; the default campaign run function, key
``run_function: auv_dive_campaign.batched:run``) gives the same outcomes as
`closed_loop.run` for each task (to rounding), but integrates every vehicle of the batch
at once: the tasks' plants are one `auv_dive_sim.plant.Plant` with a batch axis (the
same plant implementation as a single run, every per-vehicle value an (n,) array), the
laws are the batch laws of ``make_batch_controller`` (one per controller file of the
batch, stepping all its vehicles at once) and the loop is the one closed loop of
`auv_dive_sim.closed_loop` (``run_closed_loop_batch``). This module only builds the
tasks' scenarios, plants and laws and turns the run logs into outcomes.

Sensor noise keeps one generator per vehicle (a run's seed alone fixes it); a run's
metrics do not depend on the other vehicles of its batch (bit for bit, tested); between
the vectorised and the one-at-a-time path they agree to rounding (about 1e-13 relative
over 600 s: ``math`` against ``numpy`` sin/cos). The tasks of one call must share the
scenario timing (duration, rates), reference, model and actuator mode; other tasks and
groups of fewer than `MIN_BATCH` tasks (where the vectorised loop's fixed cost per step
does not pay) run one at a time.

A vehicle whose law input turns non-finite makes `run` raise (the single-run path raises
there too), so the runner retries the batch run by run and stores the same rows.
``auv_dive_campaign.closed_loop:run`` stays selectable as the run function (one run at a
time).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from auv_dive_control.laws import make_batch_controller
from auv_dive_sim.closed_loop import LawBatch, run_closed_loop_batch
from auv_dive_sim.scenario import make_batch_plant

from . import closed_loop
from .closed_loop import check_controller_file, check_scenario, coefficient_names
from .runner import RunOutcome

__all__ = ['MIN_BATCH', 'check_controller_file', 'check_scenario', 'coefficient_names', 'run']

#: fewest tasks of one timing that `run` steps together (fewer run one at a time)
MIN_BATCH = 24
#: internals the run-log metrics read (`auv_dive_control.metrics.compute_metrics`)
_METRIC_INTERNALS = ('W_norm', 'L1', 'L2', 'L3', 'L4', 'L5')


def _group_order(tasks: Sequence[Any]) -> tuple[list[int], list[tuple[int, int]]]:
    """Order tasks so each controller file's vehicles are contiguous: (order, [(a, b)])."""
    files: dict[str, list[int]] = {}
    for i, t in enumerate(tasks):
        files.setdefault(str(t.controller_file), []).append(i)
    order: list[int] = []
    groups = []
    for members in files.values():
        groups.append((len(order), len(order) + len(members)))
        order.extend(members)
    return order, groups


def _loop(tasks: Sequence[Any]) -> list[RunOutcome]:
    """Run tasks sharing one timing in lockstep; return one `RunOutcome` per task."""
    order, groups = _group_order(tasks)
    prepared = [closed_loop.prepare(tasks[i]) for i in order]
    cfgs = [cfg for _, cfg, _ in prepared]
    plant = make_batch_plant(cfgs, [vehicle for _, _, vehicle in prepared])
    cfg0 = cfgs[0]
    tc = cfg0.control_period
    laws = LawBatch([(slice(a, b), make_batch_controller(prepared[a][0].params, b - a))
                     for a, b in groups], cfg0.reference(), tc)
    metas = [{'law': controller.params.law, 'model': c.model,
              'actuator_mode': c.actuator_mode, 'control_period': tc,
              'transient': c.transient, 'divergence_bound': c.divergence_bound}
             for (controller, _, _), c in zip(prepared, cfgs)]
    logs = run_closed_loop_batch(plant, laws, int(round(cfg0.duration / tc)), tc,
                                 np.array([c.u0 for c in cfgs]),
                                 np.array([10.0 * c.divergence_bound for c in cfgs]),
                                 metas, record=_METRIC_INTERNALS, truth=False)
    out: list[Any] = [None] * len(tasks)
    for i, (log, c) in enumerate(zip(logs, cfgs)):
        out[order[i]] = RunOutcome(*closed_loop.metrics_of(log, c))
    return out


def _key(task: Any) -> str:
    cfg = closed_loop.prepare(task)[1]
    return (f'{cfg.model}:{cfg.duration}:{cfg.control_rate_hz}:{cfg.physics_dt}:'
            f'{cfg.actuator_mode}:{cfg.ref_mean}:{cfg.ref_amplitude}:{cfg.ref_omega}')


def run(tasks: Sequence[Any], min_batch: int | None = None) -> list[RunOutcome]:
    """
    Run a batch of campaign tasks; the same outcomes as `closed_loop.run` per task.

    Tasks sharing a timing go through one vectorised loop when there are at least
    ``min_batch`` of them (default `MIN_BATCH`); fewer run one at a time (the vectorised
    loop's fixed cost per control step only pays from about 20 vehicles on).
    """
    least = MIN_BATCH if min_batch is None else max(2, int(min_batch))
    groups: dict[str, list[int]] = {}
    for i, t in enumerate(tasks):
        groups.setdefault(_key(t), []).append(i)
    out: list[Any] = [None] * len(tasks)
    for members in groups.values():
        if len(members) < least:
            for i in members:
                out[i] = closed_loop.run(tasks[i])
            continue
        for i, o in zip(members, _loop([tasks[i] for i in members])):
            out[i] = o
    return out


run.batched = True  # type: ignore[attr-defined]
