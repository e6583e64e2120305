"""
The run log: one row per control instant, shared by the headless runner and bag reports.

Columns (all float arrays of equal length n, SI units, NED/FRD; NaN when unknown):

===============  =====================================================================
``t``            control instant t_k, s
``z``            depth at t_k, m (positive down)
``z_d``          desired depth, m;  ``z_d_dot`` its rate, m/s
``z_dot``        measured depth rate, m/s
``theta``        pitch, rad (+ nose up);  ``theta_d`` the law's (filtered) pitch command
``q``            pitch rate, rad/s;  ``q_d`` the law's pitch-rate command
``e_z``          z - z_d, m;  ``e_theta`` theta - theta_d, rad;  ``e_q`` q - q_d, rad/s
``tau_cmd``      torque commanded at t_k (held until t_k+1), N m
``tau_achieved`` pitch torque the actuator makes at t_k (from earlier commands), N m
``stern_plane``  achieved stern-plane angle at t_k, rad (0 with the ideal torque actuator)
``saturated``    1.0 when the law clipped its torque at its assumed authority
``b_inv_f_q``    plant truth b^-1 f_q at t_k, N m (what W_hat^T phi approximates)
``x``, ``y``     NED horizontal position, m;  ``psi`` yaw, rad
===============  =====================================================================

``internals`` (n, m) holds the controller's ``internals()`` after each step, named by
``internal_names``; ``meta`` holds free-form run information (law, config).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['COLUMNS', 'RunLog', 'RunLogBuilder']

COLUMNS: tuple[str, ...] = (
    't', 'z', 'z_d', 'z_d_dot', 'z_dot', 'theta', 'theta_d', 'q', 'q_d', 'e_z', 'e_theta',
    'e_q', 'tau_cmd', 'tau_achieved', 'stern_plane', 'saturated', 'b_inv_f_q', 'x', 'y',
    'psi')


@dataclass
class RunLog:
    """Columns (see module doc), controller internals and metadata of one run."""

    columns: dict[str, np.ndarray]
    internals: np.ndarray
    internal_names: tuple[str, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        missing = [c for c in COLUMNS if c not in self.columns]
        if missing:
            msg = f'run log lacks columns {missing}'
            raise ValueError(msg)
        n = len(self.columns['t'])
        bad = [c for c, v in self.columns.items() if len(v) != n]
        if bad or self.internals.shape != (n, len(self.internal_names)):
            msg = (f'run log columns {bad} or internals {self.internals.shape} do not match '
                   f'{n} rows x {len(self.internal_names)} internals')
            raise ValueError(msg)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.columns['t'])

    def internal(self, name: str) -> np.ndarray | None:
        """Return the internal column ``name`` or ``None`` if the law has none."""
        if name not in self.internal_names:
            return None
        return self.internals[:, self.internal_names.index(name)]

    def save_npz(self, path: str | Path) -> None:
        """Write the log to a ``.npz`` file (metadata as repr strings)."""
        arrays: dict[str, np.ndarray] = {
            'internals': self.internals,
            'internal_names': np.array(self.internal_names, dtype=str),
            'meta_keys': np.array(list(self.meta), dtype=str),
            'meta_values': np.array([repr(v) for v in self.meta.values()], dtype=str)}
        arrays.update({f'col_{k}': v for k, v in self.columns.items()})
        # numpy's stub types the keyword arrays of savez_compressed as bool
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]

    @classmethod
    def load_npz(cls, path: str | Path) -> RunLog:
        """Read a log written by :meth:`save_npz` (metadata values stay strings)."""
        with np.load(path) as data:
            cols = {k[4:]: data[k] for k in data.files if k.startswith('col_')}
            meta = dict(zip(data['meta_keys'].tolist(), data['meta_values'].tolist()))
            return cls(cols, data['internals'], tuple(data['internal_names'].tolist()), meta)


class RunLogBuilder:
    """Accumulate rows, then :meth:`finish` into a :class:`RunLog`."""

    def __init__(self, internal_names: tuple[str, ...],
                 meta: dict[str, Any] | None = None) -> None:
        self.internal_names = tuple(internal_names)
        self.meta = dict(meta or {})
        self._rows: list[tuple[float, ...]] = []
        self._internals: list[np.ndarray] = []

    def append(self, internals: np.ndarray | None = None, **values: float) -> None:
        """Add one row; missing columns become NaN, unknown names raise KeyError."""
        unknown = set(values) - set(COLUMNS)
        if unknown:
            msg = f'unknown run-log columns {sorted(unknown)}'
            raise KeyError(msg)
        nan = float('nan')
        self._rows.append(tuple(float(values.get(c, nan)) for c in COLUMNS))
        m = len(self.internal_names)
        self._internals.append(np.full(m, nan) if internals is None
                               else np.asarray(internals, dtype=float).reshape(m))

    def finish(self) -> RunLog:
        """Return the log (arrays copied out of the row buffer)."""
        arr = np.array(self._rows, dtype=float).reshape(-1, len(COLUMNS))
        cols = {c: arr[:, i].copy() for i, c in enumerate(COLUMNS)}
        ints = (np.array(self._internals) if self._internals
                else np.zeros((0, len(self.internal_names))))
        return RunLog(cols, ints.reshape(len(arr), len(self.internal_names)),
                      self.internal_names, self.meta)
