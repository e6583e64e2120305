"""
Exact discretisations shared by the laws and the reference stage, over the array backend.

Every linear filter and estimator advanced here is stepped with the exact solution of its
ODE over the control period ``T`` for the input it is given, so it is stable at every
``T > 0`` (discrete poles ``exp(lambda_i T)``):

* :func:`second_order` / :func:`ramp_step`: the type-2 (rate fed forward) second-order
  filter ``x'' = w^2 (u - x) + 2 zeta w (v - x')`` with the input over the period the
  ramp ``u(t) = u_k - v (t_k - t)`` of its own slope ``v`` (ramp-invariant; ``v = 0`` is
  the zero-order hold of the plain filter). On the ramp the error ``e = x - u`` obeys the
  homogeneous ``e'' + 2 zeta w e' + w^2 e = 0``, so one step is
  ``x_k = u_k + Phi (x - u_k + v T, x' - v)``, ``x'_k = v + ...`` with ``Phi = expm(A T)``
  of that homogeneous system: a ramp passes without lag at any ``w T``.
* :func:`exp_step`: ``x' = -a x + b`` with ``b`` held: ``x <- e x + g b``,
  ``e = exp(-a T)``, ``g = (1 - e)/a`` (``T`` for ``a = 0``).
* :func:`fin_predict`: the stern plane (first-order lag, rate limit, angle limit) in
  closed form over one period.

Functions take per-vehicle values (floats on the scalar backend, (n,) arrays on a batch)
and settings as floats; the per-period constants are plain floats computed once per
``(parameters, T)`` by the callers.
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import Generic, NamedTuple

import numpy as np
from scipy.linalg import expm

from auv_dive_core.backend import ArrayNamespace, V

__all__ = ['Phi', 'second_order', 'ramp_step', 'exp_step', 'first_order_gain', 'FinStep',
           'fin_predict']


class Phi(NamedTuple):
    """Transition matrix ``[[p00, p01], [p10, p11]]`` of ``e'' + 2 zeta w e' + w^2 e = 0``."""

    p00: float
    p01: float
    p10: float
    p11: float


@lru_cache(maxsize=256)
def second_order(omega: float, zeta: float, dt: float) -> Phi:
    """
    Return the exact transition over ``dt`` (s) of the homogeneous second-order error.

    For ``zeta = 1`` with ``a = omega dt``, ``E = exp(-a)``:
    ``Phi = [[E (1 + a), dt E], [-omega^2 dt E, E (1 - a)]]``; otherwise ``expm``.
    """
    if zeta == 1.0:
        a = omega * dt
        e = math.exp(-a)
        return Phi(e * (1.0 + a), dt * e, -omega * omega * dt * e, e * (1.0 - a))
    m = expm(np.array([[0.0, 1.0], [-omega * omega, -2.0 * zeta * omega]]) * dt)
    return Phi(float(m[0, 0]), float(m[0, 1]), float(m[1, 0]), float(m[1, 1]))


def ramp_step(p: Phi, dt: float, x: V, x_dot: V, u: V, v: V | float) -> tuple[V, V]:
    """
    One ramp-invariant step of the type-2 filter: return ``(x_k, x'_k)``.

    ``x, x_dot``: the state at the start of the period; ``u``: the input at its end
    (``u_k``); ``v``: the input's rate over the period (0: zero-order hold).
    """
    e0 = x - u + v * dt
    e1 = x_dot - v
    x_new: V = u + p.p00 * e0 + p.p01 * e1
    xd_new: V = v + p.p10 * e0 + p.p11 * e1
    return x_new, xd_new


def exp_step(rate: float, dt: float) -> tuple[float, float]:
    """``(e, g)`` of the exact step ``x <- e x + g b`` of ``x' = -rate x + b`` (b held)."""
    if rate <= 0.0:
        return 1.0, dt
    e = math.exp(-rate * dt)
    return e, -math.expm1(-rate * dt) / rate


def first_order_gain(dt: float, time_constant: float) -> float:
    """Exact gain ``1 - exp(-dt/tc)`` of ``y <- y + a (u - y)`` (``u`` held); 1 if tc = 0."""
    if time_constant <= 0.0:
        return 1.0
    return -math.expm1(-dt / time_constant)


class FinStep(NamedTuple, Generic[V]):
    """One predicted fin period: end angle and mean angle (rad), which limits bind."""

    end: V
    mean: V
    rate_limited: V | bool
    angle_limited: V | bool


def fin_predict(xp: ArrayNamespace[V], angle: V, command: V, dt: float, limit: float,
                rate: float, tc: float) -> FinStep[V]:
    """
    Predict the stern plane over one period ``dt`` from ``angle`` toward ``command`` (rad).

    The continuous model of the simulator's fin (``auv_dive_sim.actuators``): the fin
    moves toward ``target = clip(command, +-limit)`` at the lag's rate ``(target - angle)
    / tc`` but never faster than ``rate`` (rad/s). Far from the target (distance above the
    knee ``rate tc``) it slews at ``rate`` until the knee, then approaches exponentially.
    In one formula for every case, with ``d = target - angle``, ``s = sign(d)``:

    * slewing for ``t1 = clip((|d| - knee)/rate, 0, dt)``, to the remaining distance
      ``r0 = |d| - rate t1`` (the knee, or less: all of ``|d|`` within the knee);
    * then the lag for ``t2 = dt - t1``: ``end = target - s r0 E2``, ``E2 = exp(-t2/tc)``;
    * ``mean = [angle t1 + s rate t1^2/2 + target t2 - s r0 tc (1 - E2)] / dt``.

    (All slewing: ``t2 = 0``, ``end = angle + s rate dt``; within the knee: ``t1 = 0``,
    ``end = target - d exp(-dt/tc)``.) ``rate_limited``: ``|d| > knee`` (the rate limit
    binds this period); ``angle_limited``: the command is beyond the angle limit.
    """
    target = xp.clip(command, -limit, limit)
    d = target - angle
    dist = xp.abs(d)
    sgn = xp.where(d >= 0.0, 1.0, -1.0)
    knee = rate * tc
    t1 = xp.clip((dist - knee) * (1.0 / rate), 0.0, dt)
    t2 = dt - t1
    r0 = dist - rate * t1
    if tc > 0.0:
        e2 = xp.exp(t2 * (-1.0 / tc))
        lag_area = target * t2 - sgn * r0 * (tc * (1.0 - e2))
    else:                                       # no lag: at the target once slewed there
        e2 = xp.where(t2 > 0.0, xp.full(0.0), xp.full(1.0))
        lag_area = target * t2
    end = target - sgn * r0 * e2
    mean = (angle * t1 + (0.5 * rate) * sgn * t1 * t1 + lag_area) * (1.0 / dt)
    out: FinStep[V] = tuple.__new__(FinStep, (end, mean, dist > knee, command != target))
    return out          # tuple.__new__: the NamedTuple without its Python-level __new__
