"""Run report from a bag: rebuild the run log from the topics, then metrics and plots.

Rows are the control instants (``odom`` header stamps t_k); states at or after the
simulator's ``duration`` (embedded ``simulator_params``) start no control period and are
left out, as in the headless runner. Columns come from:

* ``odom``: z, theta, q, z_dot, x, y, psi via the controller's own Odometry conversion;
* ``cmd/pitch_torque``: tau_cmd, the command stamped t_k (lockstep), else the command
  nearest in time within one control period (free-running: commands carry ROS now);
* ``controller/internals``: matched to the state by the node's ``t`` label (the state
  time the law stepped on; the first step on a state wins), else, for bags without that
  label, the k-th array to the k-th command; the node's own labels (``t, z_d, z_d_dot,
  z_d_ddot, tau_cmd, safe``) are split off, the rest is the law's ``internal_names``;
  in a free-running bag a state the timer never stepped on gets the previous step's
  internals, and states before the first step are left out (the loop starts there);
* reference: ``z_d``/``z_d_dot`` labels of the internals, else z_d = z - e_z and the
  embedded reference sinusoid;
* ``sim/truth``: b_inv_f_q (by its ``t`` label); ``fins``: stern_plane and the achieved
  pitch moment ``effort[0]`` (tau_achieved), by stamp.

Metrics and plots are auv_dive_control's ``metrics``/``plots``; nothing is re-run.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from auv_dive_control.metrics import compute_metrics, format_table
from auv_dive_control.plots import plot_all
from auv_dive_control.reference import SinusoidReference
from auv_dive_control.runlog import RunLogBuilder
from auv_dive_ros import conversions as conv

from .errors import ReplayError
from .reader import Bag, open_bag
from .replay import (control_period, has_node_parameters, node_parameters, scenario,
                     simulator_parameters)

ODOM = 'odom'
CMD = 'cmd/pitch_torque'
INTERNALS = 'controller/internals'
TRUTH = 'sim/truth'
FINS = 'fins'
# The labels the controller node puts before the law's internals (auv_dive_control.node).
NODE_LABELS = ('t', 'z_d', 'z_d_dot', 'z_d_ddot', 'tau_cmd', 'safe')


def _nearest(keys: np.ndarray, ns: int, limit: int) -> int | None:
    """Index of the sorted ``keys`` entry nearest to ``ns`` within ``limit`` ns, or None."""
    if not len(keys):
        return None
    i = int(np.searchsorted(keys, ns))
    best = None
    for j in (i - 1, i):
        if 0 <= j < len(keys) and abs(int(keys[j]) - ns) <= limit and (
                best is None or abs(int(keys[j]) - ns) < abs(int(keys[best]) - ns)):
            best = j
    return best


def _internals(bag: Bag, cmd_order: list[int]
               ) -> tuple[tuple[str, ...], dict[int, np.ndarray], dict[int, dict[str, float]]]:
    """Law internals and node labels by state stamp (ns); see the module doc."""
    rows: dict[int, np.ndarray] = {}
    extra: dict[int, dict[str, float]] = {}
    names: tuple[str, ...] = ()
    topic = bag.resolve(INTERNALS)
    if topic is None:
        return names, rows, extra
    split = 0
    for k, (_, m) in enumerate(bag.decoded([topic])):
        if not names:
            names = conv.labelled_array_names(m)
            split = len(NODE_LABELS) if names[:len(NODE_LABELS)] == NODE_LABELS else 0
        if len(m.data) != len(names):
            continue
        data = np.asarray(m.data, dtype=float)
        if split:
            ns = round(float(data[0]) * 1e9)
        elif k < len(cmd_order):
            ns = cmd_order[k]
        else:
            continue
        if ns not in rows:
            rows[ns] = data[split:]
            extra[ns] = dict(zip(NODE_LABELS, data[:split].tolist()))
    return names[split:], rows, extra


def run_log_from_bag(bag: str | os.PathLike[str] | Bag, label: str = '') -> Any:
    """Rebuild an ``auv_dive_control.runlog.RunLog`` from a bag's topics.

    Raises:
        MissingTopicsError: ``odom`` or ``cmd/pitch_torque`` missing (named).
    """
    bag = bag if isinstance(bag, Bag) else open_bag(bag)
    need = bag.require([ODOM, CMD])
    cmds: dict[int, float] = {}
    cmd_order: list[int] = []
    for _, m in bag.decoded([need[CMD]]):
        ns = conv.stamp_to_nanoseconds(m.header.stamp)
        try:
            cmds[ns] = conv.wrench_to_pitch_torque(m)
        except conv.ConversionError:
            cmds[ns] = float('nan')
        cmd_order.append(ns)
    cmd_keys = np.array(sorted(cmds), dtype=np.int64)
    names, internals, extra = _internals(bag, cmd_order)
    truth: dict[int, float] = {}
    topic = bag.resolve(TRUTH)
    if topic is not None:
        for _, m in bag.decoded([topic]):
            try:
                d = conv.labelled_array_to_dict(m)
            except conv.ConversionError:
                continue
            if 't' in d:
                truth[round(d['t'] * 1e9)] = d.get('b_inv_f_q', float('nan'))
    fins: dict[int, tuple[float, float]] = {}
    topic = bag.resolve(FINS)
    if topic is not None:
        for _, m in bag.decoded([topic]):
            try:
                ds, _ = conv.joint_state_to_fins(m)
            except conv.ConversionError:
                continue
            if ds is not None:
                effort = float(m.effort[0]) if len(m.effort) else float('nan')
                fins[conv.stamp_to_nanoseconds(m.header.stamp)] = (float(ds), effort)
    cfg = scenario(bag)
    ref_fn = _reference(bag, cfg)
    period = control_period(bag) or 0.02
    limit = round(period * 1e9)
    sim = simulator_parameters(bag)
    duration = float(sim.get('duration', 0.0) or 0.0)
    end_ns = round(duration * 1e9) if duration > 0 else None
    idx = {n: i for i, n in enumerate(names)}
    nan = float('nan')
    meta: dict[str, Any] = {'source': str(bag.path), 'law': _law(bag), 'stopped_at': None,
                            'control_period': period}
    if cfg is not None:
        meta.update(transient=cfg.transient, divergence_bound=cfg.divergence_bound,
                    model=cfg.model)
    if sim:
        meta.update(actuator_mode=sim.get('actuator_mode'), duration=duration,
                    lockstep=sim.get('lockstep'))
    if bag.truncated:
        meta['truncated'] = bag.problem
    log = RunLogBuilder(names, meta)

    def get(row: np.ndarray | None, key: str) -> float:
        return float(row[idx[key]]) if row is not None and key in idx else nan

    free_running = sim.get('lockstep') is False
    held: tuple[np.ndarray | None, dict[str, float]] = (None, {})
    skipped = filled = 0
    no_cmd: list[float] = []
    for _, m in bag.decoded([need[ODOM]]):
        ns = conv.stamp_to_nanoseconds(m.header.stamp)
        if end_ns is not None and ns >= end_ns:
            continue
        try:
            f = conv.odometry_to_state_fields(m)
        except conv.ConversionError:
            continue
        row = internals.get(ns)
        node = extra.get(ns, {})
        if free_running:
            # The timer steps on the latest state: a state it never stepped on sees the
            # law's internals of the previous step; the loop starts at the first step.
            if row is not None:
                held = (row, node)
            elif held[0] is None:
                skipped += 1
                continue
            else:
                row, node = held
                filled += 1
        z = float(f.eta[2])
        ref = ref_fn(f.t) if ref_fn is not None else None
        if 'z_d' in node:
            z_d, z_d_dot = node['z_d'], node['z_d_dot']
        else:
            e_z = get(row, 'e_z')
            z_d = z - e_z if math.isfinite(e_z) else (ref.z_d if ref is not None else nan)
            z_d_dot = ref.z_d_dot if ref is not None else nan
        tau = cmds.get(ns)
        if tau is None:
            # lockstep: the command carries the state's stamp exactly; else nearest
            j = None if sim.get('lockstep') is True else _nearest(cmd_keys, ns, limit)
            if j is None:
                # No command recorded for this state: not a control period the bag
                # describes (bag cut before the command, recording started late, a
                # lost sample), so it is left out and counted, never called divergence.
                no_cmd.append(f.t)
                continue
            tau = cmds[int(cmd_keys[j])]
        ds, effort = fins.get(ns, (nan, nan))
        log.append(row, t=f.t, z=z, z_d=z_d, z_d_dot=z_d_dot, z_dot=f.z_dot,
                   theta=f.eta[4], theta_d=get(row, 'theta_d'), q=f.nu[4],
                   q_d=get(row, 'q_d'), e_z=z - z_d, e_theta=get(row, 'e_theta'),
                   e_q=get(row, 'e_q'), tau_cmd=tau, tau_achieved=effort,
                   stern_plane=ds, saturated=get(row, 'saturated'),
                   b_inv_f_q=truth.get(ns, nan), x=f.eta[0], y=f.eta[1], psi=f.eta[5])
    out = log.finish()
    _note_missing_commands(out, no_cmd)
    if free_running:
        out.meta.update(states_before_first_step=skipped, internals_held=filled)
    if len(out) > 1:
        out.meta['gaps'] = int(np.count_nonzero(np.diff(out['t']) > 1.5 * period))
    if not len(out):
        msg = f'bag {str(bag.path)!r}: no readable {ODOM} message with a recorded command'
        raise ReplayError(msg)
    if label:
        out.meta['label'] = label
    return out


def _note_missing_commands(log: Any, no_cmd: list[float]) -> None:
    """Put the states left out for lack of a command into ``log.meta`` (where they are).

    ``commands_start`` (s): states before the first recorded command (a recording that
    started late); ``ends_at`` (s): the last complete period when states after it have no
    command (a truncated or recovered bag); ``states_without_command``: those in between.
    """
    if not no_cmd:
        return
    t = log['t']
    first = float(t[0]) if len(t) else math.inf
    last = float(t[-1]) if len(t) else -math.inf
    lead = [x for x in no_cmd if x < first]
    tail = [x for x in no_cmd if x > last]
    log.meta['states_without_command'] = len(no_cmd) - len(lead) - len(tail)
    if lead:
        log.meta['commands_start'] = first
        log.meta['states_before_first_command'] = len(lead)
    if tail:
        log.meta['ends_at'] = last
        log.meta['states_after_last_command'] = len(tail)


def _reference(bag: Bag, cfg: Any) -> Any:
    """Return the sinusoid the controller followed (node file if embedded, else scenario)."""
    if has_node_parameters(bag):
        node = node_parameters(bag)
        if node['reference.mode'] != 'sinusoid':
            return None
        return SinusoidReference(float(node['reference.mean']),
                                 float(node['reference.amplitude']),
                                 float(node['reference.omega']))
    return cfg.reference() if cfg is not None else None


def _law(bag: Bag) -> str:
    text = bag.run_config.get('controller_params', '')
    for line in text.splitlines():
        key, _, value = line.strip().partition(':')
        if key == 'law':
            return value.split('#')[0].strip().strip('\'"')
    return 'unknown'


def effective_transient(log: Any, transient: float | None = None) -> tuple[float, str]:
    """Return the transient (s) the metrics skip, and a note when it had to be shortened.

    A run that ends before the scenario's transient (a short test run) would have no
    steady-state samples (a blank table that calls the run diverged); then the first
    quarter of the run is skipped instead, and the note says so.
    """
    t = log['t']
    value = float(log.meta.get('transient', 100.0) if transient is None else transient)
    if transient is None and len(t) and value >= float(t[-1]):
        short = 0.25 * float(t[-1] - t[0]) + float(t[0])
        note = (f'note: {log.meta.get("label", "run")} ends at {float(t[-1]):.1f} s, before '
                f'the scenario transient of {value:g} s; metrics use t >= {short:.2f} s')
        return short, note
    return value, ''


def _completeness_notes(label: str, log: Any) -> list[str]:
    """Lines saying which part of the run a truncated/partial bag's metrics cover."""
    out = []
    if log.meta.get('truncated'):
        out.append(f'note: {label} is truncated/damaged ({log.meta["truncated"]}); '
                   f'metrics cover what was readable')
    if log.meta.get('commands_start') is not None:
        out.append(f'note: {label}: first recorded command at t = '
                   f'{log.meta["commands_start"]:.3f} s; '
                   f'{log.meta["states_before_first_command"]} earlier state(s) left out')
    if log.meta.get('ends_at') is not None:
        out.append(f'note: {label} ends at the last complete period, t = '
                   f'{log.meta["ends_at"]:.3f} s ({log.meta["states_after_last_command"]} '
                   f'later state(s) without a command left out)')
    if log.meta.get('states_without_command'):
        out.append(f'WARNING: {label}: {log.meta["states_without_command"]} state(s) '
                   'without a recorded command left out')
    return out


def report(bags: list[str | os.PathLike[str]], out_dir: str | os.PathLike[str] | None = None,
           transient: float | None = None) -> tuple[str, list[Path]]:
    """Metrics table (text) of one or more bags and, with ``out_dir``, the paper's plots.

    Labels are the bags' directory names (with the law). ``transient`` (s) defaults to
    the embedded scenario's (see :func:`effective_transient` for runs shorter than it).
    Returns (table, plot paths).
    """
    logs = {}
    for path in bags:
        bag = open_bag(path)
        log = run_log_from_bag(bag)
        label = f'{bag.path.name} ({log.meta["law"]})'
        log.meta['label'] = label
        logs[label] = log
    results, notes = {}, []
    for label, log in logs.items():
        value, note = effective_transient(log, transient)
        results[label] = compute_metrics(log, value)
        if note:
            notes.append(note)
        if log.meta.get('gaps'):
            notes.append(f'WARNING: {label} has {log.meta["gaps"]} gap(s) in its state '
                         'stream (states lost or not recorded)')
        notes.extend(_completeness_notes(label, log))
    table = '\n'.join([format_table(results)] + notes)
    plots = plot_all(logs, Path(out_dir)) if out_dir is not None else []
    return table, plots
