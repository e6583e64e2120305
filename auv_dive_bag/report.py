"""Run report from a bag: rebuild the run log from the topics, then metrics and plots.

Rows are the control instants (``odom`` header stamps t_k). Columns come from:
``odom`` (z, theta, q, z_dot, x, y, psi via the controller's own Odometry conversion),
``cmd/pitch_torque`` (tau_cmd, matched by stamp), ``controller/internals`` (labelled;
the k-th array belongs to the k-th command: the controller publishes both per step),
``sim/truth`` (b_inv_f_q, matched by its ``t`` label), ``fins`` (stern_plane, by stamp)
and the reference (z_d = z - e_z from the internals; z_d_dot from the embedded
scenario's sinusoid). Metrics and plots are auv_dive_control's ``metrics``/``plots``;
nothing is re-run.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ReplayError
from .reader import Bag, open_bag
from .replay import scenario

ODOM = 'odom'
CMD = 'cmd/pitch_torque'
INTERNALS = 'controller/internals'
TRUTH = 'sim/truth'
FINS = 'fins'


def run_log_from_bag(bag: str | os.PathLike[str] | Bag, label: str = '') -> Any:
    """Rebuild an ``auv_dive_control.runlog.RunLog`` from a bag's topics.

    Raises:
        MissingTopicsError: ``odom`` or ``cmd/pitch_torque`` missing (named).
    """
    from auv_dive_control.runlog import RunLogBuilder
    from auv_dive_interfaces import conversions as conv

    bag = bag if isinstance(bag, Bag) else open_bag(bag)
    need = bag.require([ODOM, CMD])
    cmds: dict[int, float] = {}
    cmd_order: list[int] = []
    for _, m in bag.decoded([need[CMD]]):
        ns = conv.stamp_to_nanoseconds(m.header.stamp)
        cmds[ns] = conv.wrench_to_pitch_torque(m)
        cmd_order.append(ns)
    internals: dict[int, np.ndarray] = {}
    names: tuple[str, ...] = ()
    topic = bag.resolve(INTERNALS)
    if topic is not None:
        for k, (_, m) in enumerate(bag.decoded([topic])):
            if not names:
                names = conv.labelled_array_names(m)
            if k < len(cmd_order) and len(m.data) == len(names):
                internals[cmd_order[k]] = np.asarray(m.data, dtype=float)
    truth: dict[int, float] = {}
    topic = bag.resolve(TRUTH)
    if topic is not None:
        for _, m in bag.decoded([topic]):
            d = conv.labelled_array_to_dict(m)
            if 't' in d:
                truth[round(d['t'] * 1e9)] = d.get('b_inv_f_q', float('nan'))
    fins: dict[int, float] = {}
    topic = bag.resolve(FINS)
    if topic is not None:
        for _, m in bag.decoded([topic]):
            ds, _ = conv.joint_state_to_fins(m)
            if ds is not None:
                fins[conv.stamp_to_nanoseconds(m.header.stamp)] = float(ds)
    cfg = scenario(bag)
    ref_fn = cfg.reference() if cfg is not None else None
    idx = {n: i for i, n in enumerate(names)}
    nan = float('nan')
    meta: dict[str, Any] = {'source': str(bag.path), 'law': _law(bag)}
    if cfg is not None:
        meta.update(transient=cfg.transient, divergence_bound=cfg.divergence_bound,
                    model=cfg.model, control_period=cfg.control_period)
    if bag.truncated:
        meta['truncated'] = bag.problem
    log = RunLogBuilder(names, meta)

    def get(row: np.ndarray | None, key: str) -> float:
        return float(row[idx[key]]) if row is not None and key in idx else nan

    for _, m in bag.decoded([need[ODOM]]):
        f = conv.odometry_to_state_fields(m)
        ns = conv.stamp_to_nanoseconds(m.header.stamp)
        row = internals.get(ns)
        e_z = get(row, 'e_z')
        z = float(f.eta[2])
        ref = ref_fn(f.t) if ref_fn is not None else None
        z_d = z - e_z if np.isfinite(e_z) else (ref.z_d if ref is not None else nan)
        log.append(row, t=f.t, z=z, z_d=z_d, z_d_dot=ref.z_d_dot if ref else nan,
                   z_dot=f.z_dot, theta=f.eta[4], theta_d=get(row, 'theta_d'), q=f.nu[4],
                   q_d=get(row, 'q_d'), e_z=z - z_d, e_theta=get(row, 'e_theta'),
                   e_q=get(row, 'e_q'), tau_cmd=cmds.get(ns, nan),
                   stern_plane=fins.get(ns, nan), saturated=get(row, 'saturated'),
                   b_inv_f_q=truth.get(ns, nan), x=f.eta[0], y=f.eta[1], psi=f.eta[5])
    out = log.finish()
    if not len(out):
        msg = f'bag {str(bag.path)!r}: no readable {ODOM} messages'
        raise ReplayError(msg)
    if label:
        out.meta['label'] = label
    return out


def _law(bag: Bag) -> str:
    text = bag.run_config.get('controller_params', '')
    for line in text.splitlines():
        key, _, value = line.strip().partition(':')
        if key == 'law':
            return value.split('#')[0].strip().strip('\'"')
    return 'unknown'


def report(bags: list[str | os.PathLike[str]], out_dir: str | os.PathLike[str] | None = None,
           transient: float | None = None) -> tuple[str, list[Path]]:
    """Metrics table (text) of one or more bags and, with ``out_dir``, the paper's plots.

    Labels are the bags' directory names (with the law). Returns (table, plot paths).
    """
    from auv_dive_control.metrics import compute_metrics, format_table
    from auv_dive_control.plots import plot_all

    logs = {}
    for path in bags:
        bag = open_bag(path)
        log = run_log_from_bag(bag)
        label = f'{bag.path.name} ({log.meta["law"]})'
        logs[label] = log
    table = format_table({k: compute_metrics(v, transient) for k, v in logs.items()})
    plots = plot_all(logs, out_dir) if out_dir is not None else []
    return table, plots
