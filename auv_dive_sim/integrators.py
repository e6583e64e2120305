"""
Fixed-step Runge-Kutta integration, kept outside the models.

The input ``u`` is held constant (zero-order hold) over each step.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Callable

import numpy as np

__all__ = ['rk4_step', 'rk4_integrate', 'rk4_step_list', 'rk4_step_rows', 'stack_rows']

Dynamics = Callable[[float, np.ndarray, Any, Any], np.ndarray]
#: ``rhs(x, u, p) -> x'`` entries, x a float list or a (k, n) array (rows)
ListDynamics = Callable[[Any, Any, Any], list[Any]]


def rk4_step(f: Dynamics, t: float, x: np.ndarray, u: Any, p: Any, dt: float) -> np.ndarray:
    """
    One classical RK4 step of ``x' = f(t, x, u, p)``; returns a new array.

    Works for any array shape ``f`` accepts (e.g. (12,) or a batch (12, n)).
    """
    h2 = 0.5 * dt
    k1 = f(t, x, u, p)
    k2 = f(t + h2, x + h2 * k1, u, p)
    k3 = f(t + h2, x + h2 * k2, u, p)
    k4 = f(t + dt, x + dt * k3, u, p)
    return x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def rk4_integrate(f: Dynamics, t0: float, x0: np.ndarray, u: Any, p: Any, dt: float,
                  n_steps: int, trajectory: bool = False) -> np.ndarray:
    """
    Take ``n_steps`` RK4 steps of size ``dt`` from ``(t0, x0)`` with ``u`` held.

    Returns
    -------
    numpy.ndarray
        The final state, or with ``trajectory=True`` all states, shape
        ``(n_steps + 1, *x0.shape)``.

    """
    if n_steps < 0:
        msg = f'n_steps must be >= 0, got {n_steps}'
        raise ValueError(msg)
    x = np.array(x0, dtype=float)
    out = [x] if trajectory else None
    for k in range(n_steps):
        x = rk4_step(f, t0 + k * dt, x, u, p, dt)
        if out is not None:
            out.append(x)
    return np.stack(out) if out is not None else x


def rk4_step_list(rhs: ListDynamics, x: Sequence[float], u: Sequence[Any], p: Any,
                  dt: float) -> list[float]:
    """
    One RK4 step on Python float lists for a time-invariant ``rhs(x, u, p) -> list``.

    The single-vehicle hot path: no numpy array is built.
    """
    h2 = 0.5 * dt
    k1 = rhs(x, u, p)
    k2 = rhs([a + h2 * b for a, b in zip(x, k1)], u, p)
    k3 = rhs([a + h2 * b for a, b in zip(x, k2)], u, p)
    k4 = rhs([a + dt * b for a, b in zip(x, k3)], u, p)
    h6 = dt / 6.0
    return [a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]


def stack_rows(rows: Sequence[Any]) -> np.ndarray:
    """Stack k per-vehicle entries ((n,) arrays or floats) into a new (k, n) array."""
    return np.stack(np.broadcast_arrays(*rows))


def rk4_step_rows(rhs: ListDynamics, x: np.ndarray, u: Sequence[Any], p: Any,
                  dt: float) -> np.ndarray:
    """
    One RK4 step of a batch: ``x`` (k, n), ``rhs(x, u, p)`` -> k entries of shape (n,).

    The batch counterpart of :func:`rk4_step_list` (same stages, same combination);
    returns a new (k, n) array.
    """
    h2 = 0.5 * dt
    k1 = stack_rows(rhs(x, u, p))
    k2 = stack_rows(rhs(x + h2 * k1, u, p))
    k3 = stack_rows(rhs(x + h2 * k2, u, p))
    k4 = stack_rows(rhs(x + dt * k3, u, p))
    out: np.ndarray = x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return out
